"""Structural derivatives of the design path against central differences of the whole fresh chain.

    python cases/afw_like/check_structure_derivatives.py [--out reports/afw_like]   # writes structure-derivatives.md

At the baseline and at a design far from it, at the flutter-only path's first gains stable at q_d: the analytic
derivatives of the lowest instability q_inst, q_f, omega_f and the gain margins of loops 2 and 4 with respect to
the five structural variables, as the optimiser gets them (OpenMDAO totals of the multi-design-basis case,
Eq. 15-19 with Eq. 25-26), beside

- central differences of the design path itself (the same model, the state space re-solved at p +- h: checks
  the analytic derivatives), and
- central differences of the fresh chain (the FE model at p +- h, 24 new modes, new doublet-lattice tables, the
  exact frequency-domain solution on them: no basis, no fit; checks the method).

The fresh chain differs from the design path by the basis's and the fit's errors and by their derivatives, so the
third column agrees with the first to a few per cent, not to round-off; the report says how close.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from omase.case import load_case, write_atomic_text
from omase.om.group import problem_from_case
from omase.stability.frequency_domain import exact_flutter, exact_margins
from omase.structure.beam import assemble, modal_analysis

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.append(str(HERE))  # generate.py and compare_bases.py, beside this script
import compare_bases  # noqa: E402
import generate as gen  # noqa: E402
import study_flutter_path  # noqa: E402

OUTS = ("q_inst", "q_f", "omega_f", "gm_pos_db")
LOOPS = [(1, 0), (3, 0)]
H = 1e-3  # central-difference step in the structural variables (gauges ~1, balance mass 0..1)
DESIGNS = {"baseline": gen.P0, "far design": np.array([1.909, 1.110, 1.039, 0.5, 0.4])}


def start_gains() -> np.ndarray:
    """The flutter-only path's first gains stable at q_d (the structure study's start)."""
    fp = study_flutter_path.shared_path(load_case(HERE / "afw_like.yaml"), None)
    return next(pt["G"] for pt in fp["path"] if pt["stable_at_qd"] and pt["q_f"] is not None)


def path_problem(case, G):
    prob = problem_from_case(case, struct="case", loops=LOOPS, objective=False)
    prob.set_val("G", G)
    return prob


def path_values(prob, p) -> dict[str, np.ndarray]:
    prob.set_val("p_struct", p)
    prob.run_model()
    return {k: np.array(prob.get_val(k), float).ravel() for k in OUTS}


def fresh_values(p, G) -> dict[str, np.ndarray]:
    """The fresh chain at p: FE beam, N_REF modes, DLM tables, exact flutter and margins."""
    bm = gen.fe_beam(p)
    K, M, _ = assemble(bm)
    md = modal_analysis(bm, compare_bases.N_REF)
    sysx = compare_bases.exact_system(md.phi, md.phi.T @ M @ md.phi, md.phi.T @ K @ md.phi, G)
    ex = exact_flutter(sysx, gen.Q_MAX)
    q_inst = min(q for q in (ex.q_f, ex.divergence_q) if q is not None)
    gm = [exact_margins(sysx, gen.Q_DESIGN, *ij)["gm_pos"][0] for ij in LOOPS]
    return {
        "q_inst": np.array([q_inst]),
        "q_f": np.array([ex.q_f]),
        "omega_f": np.array([ex.omega_f]),
        "gm_pos_db": np.array(gm),
    }


def central(f, p) -> dict[str, np.ndarray]:
    cols: dict[str, list] = {}
    for i in range(p.size):
        e = np.zeros(p.size)
        e[i] = H
        hi, lo = f(p + e), f(p - e)
        for k in OUTS:
            cols.setdefault(k, []).append((hi[k] - lo[k]) / (2 * H))
    return {k: np.array(v).T for k, v in cols.items()}  # (n_out, nv)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE.parents[1] / "reports" / "afw_like", help="report folder")
    args = ap.parse_args(argv)
    case = load_case(HERE / "afw_like_structure.yaml")
    G = start_gains()
    names = [str(x) for x in case.design["names"]]
    lines = [
        "# AFW-like wing: structural derivatives of the design path against the fresh chain",
        "",
        "Written by `python cases/afw_like/check_structure_derivatives.py`. Gains: the flutter-only path's first point",
        f"stable at q_d (G2 = {G[1, 0]:.4f}, G4 = {G[3, 0]:.4f}). Per output and structural variable: the analytic",
        "derivative of the design path (OpenMDAO totals, multi-design basis, Eq. 15-19 with Eq. 25-26) / central",
        f"differences of the design path (h = {H:g}) / central differences of the fresh chain (FE model,",
        f"{compare_bases.N_REF} new modes, new DLM tables, exact solution; no basis, no fit). The last columns: the",
        "largest difference of each row, relative to the row's largest entry.",
        "",
    ]
    for dname, p in DESIGNS.items():
        prob = path_problem(case, G)
        prob.set_val("p_struct", p)
        prob.run_model()
        tot = prob.compute_totals(of=list(OUTS), wrt=["p_struct"])
        fd_path = central(lambda x, pr=prob: path_values(pr, x), p)
        fd_fresh = central(lambda x: fresh_values(x, G), p)
        v0 = path_values(prob, p)
        f0 = fresh_values(p, G)
        lines += [
            f"## {dname}: " + ", ".join(f"{n} = {x:g}" for n, x in zip(names, p)),
            "",
            "Values: design path / fresh chain: "
            + "; ".join(
                f"{k} {', '.join(f'{a:.4g}' for a in v0[k])} / {', '.join(f'{b:.4g}' for b in f0[k])}" for k in OUTS
            ),
            "",
            "| output | " + " | ".join(names) + " | analytic vs FD path | analytic vs FD fresh |",
            "|---|" + "---|" * len(names) + "---|---|",
        ]
        for k in OUTS:
            an = np.atleast_2d(tot[k, "p_struct"])
            for r in range(an.shape[0]):
                label = k if an.shape[0] == 1 else f"{k} [loop {LOOPS[r][0] + 1}]"
                scale = max(np.max(np.abs(an[r])), 1e-300)
                e_path = np.max(np.abs(an[r] - fd_path[k][r])) / scale
                e_fresh = np.max(np.abs(an[r] - fd_fresh[k][r])) / scale
                cells = [f"{a:.4g} / {b:.4g} / {c:.4g}" for a, b, c in zip(an[r], fd_path[k][r], fd_fresh[k][r])]
                lines.append(f"| {label} | " + " | ".join(cells) + f" | {e_path:.1e} | {e_fresh:.1e} |")
        lines.append("")
        prob.cleanup()
    args.out.mkdir(parents=True, exist_ok=True)
    write_atomic_text(args.out / "structure-derivatives.md", "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
