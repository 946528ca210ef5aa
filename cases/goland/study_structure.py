"""Structural design of the Goland wing in design modes that follow the structure (docs/structure.md).

    python cases/goland/study_structure.py [--out reports/goland] [--quiet] [--cost]

Design variables: the EI and GJ scale of four spanwise zones (0.5..2; the material that carries them is 15 % + 15 %
of the section's mass). SLSQP minimises the wing's structural mass subject to FM >= 0.44 at q_d = 9000 Pa (flutter
at 140 m/s, q_f >= 12960 Pa; the baseline flutters at 11379 Pa), in design cycles (``omase.om.design_modes``):
each cycle the lowest six modes of the 20-vector zone basis (``goland_structure.yaml``) at its start design, their
strip-theory GAFs from the basis's tables and their own automatic fit, an optimise - verify - refit run on them,
the design it ends at the next cycle's start. Cycle 0 is the design a fixed basis of the baseline's six modes gives.
Every design is checked against a fresh modal analysis of the modified FE model (new modes, new strip-theory
tables, exact, and with six modes and their own fit), and the derivatives of q_f and omega_f against central
differences of that fresh chain. The report has no wall times (``--cost`` prints them: docs/structure.md).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _generator():
    """cases/goland/generate.py under a name of its own (the AFW-like case has a generate.py too)."""
    import importlib.util

    name = "goland_generate"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, HERE / "generate.py")
        sys.modules[name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules[name])
    return sys.modules[name]


gen = _generator()

from omase.aero.strip import strip_gaf  # noqa: E402
from omase.case import Case, load_case  # noqa: E402
from omase.fits import fit_case  # noqa: E402
from omase.outputs import folder, write_atomic_text  # noqa: E402
from omase.reproducible import PIN_FLAG, is_pinned, pinned_environment  # noqa: E402
from omase.stability.flutter import flutter  # noqa: E402
from omase.stability.frequency_domain import FDSystem, exact_flutter  # noqa: E402
from omase.statespace import ASEModel  # noqa: E402
from omase.structure.beam import assemble, modal_analysis  # noqa: E402
from omase.structure.design_modes import design_mode_case  # noqa: E402
from omase.structure.modification import ModalBasis, modified_matrices  # noqa: E402
from omase.verification import tolerance_of, verify  # noqa: E402

CASE = HERE / "goland_structure.yaml"
FM_REQ = 0.44
SLSQP_MAXITER, SLSQP_TOL = 100, 1e-9
N_REF = 12  # modes of the fresh reference (converged: 6 modes move q_f by 1e-5 at the 30 % design)
AGREE = 0.01  # q_f and omega_f of the design path within 1 % of the fresh analysis (the issue's bound)
H = 1e-3  # central-difference step of the structural variables (truncation ~h^2: 1e-6 of the derivatives)
P30 = np.r_[[1.3, 0.7, 1.3, 0.7], [0.7, 1.3, 0.7, 1.3]]  # a zone design 30 % away from the baseline


def slsqp():
    import openmdao.api as om

    return om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=SLSQP_MAXITER, tol=SLSQP_TOL, disp=False)


def fresh_case(p: np.ndarray, n: int, template: Case) -> Case:
    """A fresh modal analysis of the FE model at ``p``: ``n`` new modes, new strip-theory tables (to k = 60), the
    template's flight condition; no design variables."""
    bm = gen.zone_beam(p)
    K, M, _ = assemble(bm)
    md = modal_analysis(bm, n, K, M)
    phi = md.phi
    return replace(
        template,
        name=f"Goland wing at p = {list(np.round(p, 4))}: fresh {n} modes",
        Ms=phi.T @ M @ phi,
        Ks=phi.T @ K @ phi,
        Bs=np.zeros((n, n)),
        Mc=np.zeros((n, 0)),
        Qs=strip_gaf(gen.beam(), phi, template.k, gen.B, gen.A),
        Qc=np.zeros((template.k.size, n, 0), complex),
        modes=[f"mode {i + 1}" for i in range(n)],
        path=None,
        design=None,
        design_file=None,
        input_files=[],
    )


def exact(case: Case) -> tuple[float | None, float | None]:
    """q_f [Pa], omega_f [rad/s] of the case's own tables (the exact frequency-domain solution, no fit)."""
    ex = exact_flutter(FDSystem.from_case(case), case.q_max)
    return ex.q_f, ex.omega_f


def state_space(case: Case, rfa=None) -> dict:
    """q_f, omega_f of the state-space model (the case's automatic fit unless ``rfa``) with the exact check."""
    m = ASEModel.from_case(case, fit_case(case) if rfa is None else rfa)
    f = flutter(m, case.q_max)
    v = verify(m, f, None, tolerance_of(case), q_unit="Pa")
    return {"q_f": f.q_f, "omega_f": f.omega_f, "q_x": v.q_f_exact, "w_x": v.omega_f_exact}


def frequencies(case: Case, n: int = 3) -> np.ndarray:
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(case.Ms, case.Ks)).real)
    return np.sqrt(np.abs(w2[:n]))


def in_basis(case20: Case, base6: Case, p: np.ndarray) -> tuple[Case, Case]:
    """The 20-vector basis and the baseline's six modes at ``p`` with Eq. 25-26 (their own tables)."""
    out = []
    for c in (case20, base6):
        Ms, Ks, _ = modified_matrices(ModalBasis.from_design(c.design), p)
        out.append(replace(c, Ms=Ms, Ks=Ks))
    return out[0], out[1]


def check(label: str, p: np.ndarray, case20: Case, base6: Case, path_rfa=None) -> dict:
    """A design five ways: the design path (its design modes at ``p``; ``path_rfa`` the fit the optimiser used,
    else their own fit), the baseline's six modes and the 20-vector basis with Eq. 25-26 (exact), a fresh six-mode
    analysis with its own fit, and the reference: a fresh analysis with N_REF modes, exact."""
    dm = design_mode_case(case20, p, gen.DESIGN_MODES)
    b20, b6 = in_basis(case20, base6, p)
    f6 = fresh_case(p, gen.N_MODES, replace(case20, k=gen.K_TABLE))
    ref = fresh_case(p, N_REF, case20)
    rows = {
        "design path (6 design modes, fit)": dict(state_space(dm, path_rfa), w=frequencies(dm)),
        "baseline six modes (Eq. 25-26)": dict(zip(("q_x", "w_x"), exact(b6)), w=frequencies(b6)),
        "20-vector basis (Eq. 25-26)": dict(zip(("q_x", "w_x"), exact(b20)), w=frequencies(b20)),
        "fresh six modes (FE, strip theory, fit)": dict(state_space(f6), w=frequencies(f6)),
    }
    q_ref, w_ref = exact(ref)
    for r in rows.values():
        r["off"] = []
        for src, qk, wk in (("exact", "q_x", "w_x"), ("state space", "q_f", "omega_f")):
            for name, key, ref_v in (("q_f", qk, q_ref), ("omega_f", wk, w_ref)):
                if key not in r:
                    continue
                a = r[key]
                if (a is None) != (ref_v is None):
                    r["off"].append(f"{name} ({src}) {a} vs {ref_v}")
                elif a is not None and abs(a / ref_v - 1) > AGREE:
                    r["off"].append(f"{name} ({src}) {100 * (a / ref_v - 1):+.2f} %")
    rows[f"reference: fresh {N_REF} modes (exact)"] = {"q_x": q_ref, "w_x": w_ref, "w": frequencies(ref)}
    return {"label": label, "p": p, "rows": rows}


def derivatives(p: np.ndarray, case20: Case) -> dict:
    """d q_f / dp and d omega_f / dp at ``p`` five ways: analytic (OpenMDAO totals of the design path on its design
    modes at ``p``); central differences of the same model (the fit and the modes fixed: the model the optimiser
    sees); of its exact solution (the modes held, no fit); of the exact solution of the design modes re-solved at
    p +- h e_i; and of the fresh chain (FE at p +- h e_i, N_REF new modes, new strip tables, exact)."""
    from omase.om import problem_from_case

    dm = design_mode_case(case20, p, gen.DESIGN_MODES)
    prob = problem_from_case(dm, rfa=fit_case(dm), struct="case")
    prob.run_model()
    tot = prob.compute_totals(of=["q_f", "omega_f"], wrt=["p_struct"], return_format="dict")
    ana = np.array([tot["q_f"]["p_struct"].ravel(), tot["omega_f"]["p_struct"].ravel()])
    basis = ModalBasis.from_design(dm.design)
    own, held, resolved, chain = (np.zeros_like(ana) for _ in range(4))
    for i in range(p.size):
        vals = []
        for s in (1, -1):
            q = p.copy()
            q[i] += s * H
            prob.set_val("p_struct", q)
            prob.run_model()
            Ms, Ks, _ = modified_matrices(basis, q)
            vals.append(
                [
                    [float(prob.get_val("q_f")[0]), float(prob.get_val("omega_f")[0])],
                    exact(replace(dm, Ms=Ms, Ks=Ks)),
                    exact(design_mode_case(case20, q, gen.DESIGN_MODES)),
                    exact(fresh_case(q, N_REF, case20)),
                ]
            )
        for j, arr in enumerate((own, held, resolved, chain)):
            arr[:, i] = (np.array(vals[0][j]) - np.array(vals[1][j])) / (2 * H)
    prob.cleanup()
    return {"p": p, "analytic": ana, "own": own, "held": held, "resolved": resolved, "chain": chain}


def through_fit(p: np.ndarray, case20: Case) -> float:
    """d q_f / dp_0 by central differences of the chain through a new automatic fit (six new modes, new tables, a
    fit at each of p +- h e_0): printed, not reported (a new fit's optimum follows round-off)."""
    low = replace(case20, k=gen.K_TABLE)
    ends = []
    for s in (1, -1):
        q = p.copy()
        q[0] += s * H
        ends.append(state_space(fresh_case(q, gen.N_MODES, low))["q_f"])
    return (ends[0] - ends[1]) / (2 * H)


def pct(x: float) -> str:
    """A relative difference as a percentage with two significant digits."""
    return f"{100 * x:.2g} %"


def rel_own(d: dict) -> float:
    """The largest difference of the analytic derivatives from the design path's own central differences, relative
    to the largest entry of each output's row."""
    return max(np.max(np.abs(d["analytic"][j] - d["own"][j])) / np.max(np.abs(d["own"][j])) for j in range(2))


def _vec(p) -> str:
    return ", ".join(f"{x:.3f}" for x in p)


def _cell(r: dict, key: str, xkey: str, spec: str) -> str:
    a, b = r.get(key), r.get(xkey)
    fa = "none" if a is None else format(a, spec)
    fb = "none" if b is None else format(b, spec)
    return f"[{fb}]" if key not in r else f"{fa} [{fb}]"


DERIVATIVE_ROWS = {
    "analytic": "analytic (the design path: modes and fit held)",
    "own": "FD of the design path",
    "held": "FD of its exact solution (modes held, no fit)",
    "resolved": "FD of the exact solution, design modes re-solved",
    "chain": "FD of the fresh chain",
}


def report(case20: Case, run, checks: list[dict], ders: list[dict]) -> str:
    names = [str(x) for x in case20.design["names"]]
    mass0 = float(ModalBasis.from_design(case20.design).mass(case20.design["p0"]))
    L = [
        "# Goland wing: structural design in design modes that follow the structure",
        "",
        "Written by `python cases/goland/study_structure.py` (docs/structure.md: the method, its cost and where it "
        "stops being valid). Variables: the EI and GJ scale of four spanwise zones (0.5..2; 15 % + 15 % of the "
        "section's mass goes with them). SLSQP minimises the structural mass subject to FM >= 0.44 at "
        f"q_d = {case20.q_design:g} Pa (flutter at V = {case20.V:g} m/s, sea level: q_f >= "
        f"{(1 + FM_REQ) * case20.q_design:g} Pa), in design cycles: each the lowest {gen.DESIGN_MODES} modes of the "
        f"{case20.n}-vector zone basis at its start design, their strip-theory GAFs from the basis's tables "
        "(T^T Q(ik) T), their own automatic fit and an optimise - verify - refit run on them "
        "(`omase.om.design_modes.optimise_design_modes`). Cycle 0 is what a fixed basis of the baseline's six "
        "modes designs.",
        "",
        "## Design cycles",
        "",
        "![zones](structure-zones.png)",
        "",
    ]
    for cy in run.cycles:
        L.append(f"- {cy.line()}")
        for h in cy.result.history_lines():
            L.append(f"  - {h}")
    L += ["", f"Outcome: {run.message}.", ""]
    L += [
        "| design | " + " | ".join(names) + " | mass [kg] | q_f [Pa] | omega_f [rad/s] | verified | converged |",
        "|---" * (len(names) + 6) + "|",
    ]
    for cy in (run.cycles[0], run.cycles[-1]):
        r = cy.result
        pr = r.problem
        lab = "cycle 0 (the baseline's six modes)" if cy.index == 0 else f"final (cycle {cy.index})"
        q, w = float(pr.get_val("q_f")[0]), float(pr.get_val("omega_f")[0])
        v = r.verification
        conv = "yes" if (cy is run.cycles[-1] and run.converged) else ("NO" if cy is run.cycles[-1] else "-")
        L.append(
            f"| {lab} | {' | '.join(f'{x:.3f}' for x in cy.end)} | "
            f"{float(pr.get_val('mass_struct')[0]):.2f} | {q:.0f} [{v.q_f_exact:.0f}] | "
            f"{w:.2f} [{v.omega_f_exact:.2f}] | "
            f"{'yes' if r.verified else 'NO'} | {conv} |"
        )
    L += [
        "",
        f"Baseline mass {mass0:.2f} kg. State-space values with the exact ones of the same tables [in brackets].",
        "",
        "## Check by a fresh modal analysis",
        "",
        "Each design five ways: the design path (the lowest six modes of the 20-vector basis at the design, their "
        "GAFs T^T Q(ik) T and their fit; at the final design the fit the optimiser ended with), the baseline's six "
        "modes and the 20-vector basis with Eq. 25-26 (exact on their tables), a fresh six-mode analysis with its "
        f"own automatic fit, and the reference: a fresh modal analysis with {N_REF} modes of the modified FE model, "
        f"exact on its own strip-theory tables. State space [exact]; a row agrees when q_f and omega_f are within "
        f"{100 * AGREE:g} % of the reference.",
        "",
        "| design | model | frequencies 1-3 [rad/s] | q_f [Pa] | omega_f [rad/s] | agrees with the reference |",
        "|---|---|---|---|---|---|",
    ]
    for c in checks:
        for name, r in c["rows"].items():
            agree = "-" if "off" not in r else ("yes" if not r["off"] else "NO: " + "; ".join(r["off"]))
            L.append(
                f"| {c['label']} | {name} | {', '.join(f'{x:.2f}' for x in r['w'])} | "
                f"{_cell(r, 'q_f', 'q_x', '.0f')} | {_cell(r, 'omega_f', 'w_x', '.2f')} | {agree} |"
            )
    q_req = (1 + FM_REQ) * case20.q_design
    L += [""]
    for c in checks[:2]:
        q_ref = c["rows"][f"reference: fresh {N_REF} modes (exact)"]["q_x"]
        met = q_ref is not None and q_ref >= q_req * (1 - 1e-4)  # the fit's q_f tolerance is 1e-2: 1e-4 is round-off
        L.append(
            f"- The {c['label']} design on the fresh analysis: q_f = {q_ref:.0f} Pa, "
            + (f"the requirement q_f >= {q_req:g} Pa met." if met else f"the requirement q_f >= {q_req:g} Pa NOT met.")
        )

    def rel(d, kind):
        return max(np.max(np.abs(d[kind][j] - d["chain"][j])) / np.max(np.abs(d["chain"][j])) for j in range(2))

    L += [
        "",
        "## Derivatives against central differences of the fresh chain",
        "",
        f"d q_f / dp [Pa] and d omega_f / dp [rad/s] per variable, at the baseline and at the final design: analytic "
        f"(OpenMDAO totals of the design path on the design modes at the point: the modes and the fit held within a "
        f"cycle), central differences (h = {H:g}) of the same model, of its exact solution on the design modes' tables "
        f"(modes held, no fit), of the exact solution with the design modes re-solved at p +- h, and of the fresh "
        f"chain (FE at p +- h, {N_REF} new modes, new strip-theory tables, exact). The last column: the largest "
        "difference from the fresh chain relative to the largest entry of its row.",
        "",
        f"The analytic derivatives are those of the model the optimiser sees (its own differences agree to "
        f"{max(rel_own(d) for d in ders):.0e} of the largest entry, the differences' truncation and round-off). With "
        f"the modes held and no fit the exact solution's derivatives are within "
        f"{pct(max(rel(d, 'held') for d in ders))} of the fresh chain, and with the modes re-solved within "
        f"{pct(max(rel(d, 'resolved') for d in ders))}: holding the design modes within a cycle costs the first, the "
        f"20-vector basis the second. The rest, {pct(min(rel(d, 'analytic') for d in ders))} to "
        f"{pct(max(rel(d, 'analytic') for d in ders))}, is the rational approximation's: the automatic fit is verified "
        "on values (q_f and omega_f within 1 % at the design), not on their slopes with respect to the structure.",
        "",
    ]
    for d in ders:
        head = "| output | derivative | " + " | ".join(names) + " | largest difference |"
        L += [f"At p = [{_vec(d['p'])}]:", "", head]
        L.append("|---" * (len(names) + 3) + "|")
        for j, out in enumerate(("q_f", "omega_f")):
            scale = np.max(np.abs(d["chain"][j]))
            for kind, lab in DERIVATIVE_ROWS.items():
                diff = "-" if kind == "chain" else f"{np.max(np.abs(d[kind][j] - d['chain'][j])) / scale:.1e}"
                L.append(f"| {out} | {lab} | {' | '.join(f'{x:.4g}' for x in d[kind][j])} | {diff} |")
        L.append("")
    return "\n".join(L).rstrip("\n") + "\n"


def study(case20: Case, say=None) -> tuple:
    """The design cycles from the baseline, the fresh checks of the cycle-0 design (the baseline's six modes), the
    final design and the 30 % zone design, and the derivatives at the baseline and the final design:
    ``(run, checks, ders)`` for :func:`report`."""
    from omase.om.design_modes import optimise_design_modes

    say = say or (lambda msg: None)
    base6 = design_mode_case(case20, case20.design["p0"], gen.DESIGN_MODES)
    say("design cycles ...")
    run = optimise_design_modes(
        case20,
        gen.DESIGN_MODES,
        slsqp,
        constraints={"FM": {"lower": FM_REQ}},
        objective="mass_struct",
        struct="case",
    )
    say(f"  {run.message}")
    say("fresh modal analyses ...")
    c0, cf = run.cycles[0], run.cycles[-1]
    checks = [
        check("cycle 0", c0.end, case20, base6),
        check("final", cf.end, case20, base6, cf.result.rfa),
        check("30 % zone design", P30, case20, base6),
    ]
    say("derivatives ...")
    ders = [derivatives(case20.design["p0"].copy(), case20), derivatives(cf.end.copy(), case20)]
    return run, checks, ders


def plot(run, checks: list[dict], path: Path) -> None:
    """The zone designs along the span (EI and GJ scale: cycle 0 and the final design) and the cycles' moves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from omase.outputs import save_png

    edges = np.linspace(0.0, gen.SPAN, gen.ZONES + 1)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for cy, ls, lab in ((run.cycles[0], "--", "cycle 0 (the baseline's six modes)"), (run.cycles[-1], "-", "final")):
        for j, (kind, colour) in enumerate((("EI", "C0"), ("GJ", "C1"))):
            vals = cy.end[j * gen.ZONES : (j + 1) * gen.ZONES]
            a1.stairs(vals, edges, baseline=None, color=colour, ls=ls, lw=2, label=f"{kind} scale, {lab}")
    a1.axhline(1.0, color="0.6", lw=0.8)
    a1.set_xlabel("span station y [m]")
    a1.set_ylabel("stiffness scale of the zone [-] (bounds 0.5..2)")
    a1.set_ylim(0.4, 1.3)
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    moves = [cy.move for cy in run.cycles]
    a2.semilogy(range(len(moves)), moves, "o-", color="C2", label="largest move of a variable in the cycle")
    a2.axhline(1e-3, color="0.5", ls="--", label="convergence: 1e-3 of a variable's range")
    a2.set_xlabel("design cycle")
    a2.set_ylabel("move / (upper - lower) [-]")
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3, which="both")
    ref = f"reference: fresh {N_REF} modes (exact)"
    q0, qf = (c["rows"][ref]["q_x"] for c in checks[:2])
    fig.suptitle(
        f"Goland wing, minimum mass with q_f >= {(1 + FM_REQ) * gen.Q_DESIGN_ZONE:g} Pa: fresh-analysis q_f "
        f"{q0:.0f} Pa at cycle 0, {qf:.0f} Pa at the final design",
        wrap=True,
    )
    fig.tight_layout()
    save_png(fig, path)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Goland zone design in design modes (writes <out>/structure.md)")
    ap.add_argument("--out", type=Path, default=HERE.parents[1] / "reports" / "goland", help="output folder")
    ap.add_argument("--quiet", action="store_true", help="no line per optimiser iteration")
    ap.add_argument("--cost", action="store_true", help="also time one evaluation each way (printed, not written)")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(argv)
    if not is_pinned():
        env, _ = pinned_environment()
        if env.get(PIN_FLAG) == "1":  # the same round-off on every x86-64 machine (omase.reproducible)
            return subprocess.call([sys.executable, str(Path(__file__).resolve()), *argv], env=env)
    os.environ.setdefault("OPENMDAO_REPORTS", "0")
    from omase.errors import CaseError
    from omase.om.progress import set_sink

    try:
        out = folder(args.out.resolve(), "--out")
    except CaseError as exc:
        print(f"omase: error: {exc}", file=sys.stderr)
        return 2
    if not args.quiet:
        set_sink(lambda msg: print(msg, file=sys.stderr, flush=True))
    case20 = load_case(CASE)
    run, checks, ders = study(case20, say=lambda msg: print(msg, flush=True))
    plot(run, checks, out / "structure-zones.png")
    write_atomic_text(out / "structure.md", report(case20, run, checks, ders))
    print(f"wrote {out / 'structure.md'}")
    # Not in the report: a new fit's optimum follows round-off, and so does this difference (docs/structure.md).
    name = str(case20.design["names"][0])
    for d in ders:
        tf = through_fit(d["p"], case20)
        print(
            f"d q_f / d {name} at p = [{_vec(d['p'])}]: {tf:.4g} Pa through a new automatic fit at p +- h, "
            f"{d['chain'][0][0]:.4g} on the exact chain, {d['analytic'][0][0]:.4g} analytic"
        )
    if args.cost:
        cost(case20, run.cycles[-1].end)
    return 0


def cost(case20: Case, p: np.ndarray) -> None:
    """Wall times of one design evaluation with its gradients, a re-basis with its fit, and a fresh evaluation."""
    from omase.bench import median_time
    from omase.om import problem_from_case

    dm = design_mode_case(case20, p, gen.DESIGN_MODES)
    rfa = fit_case(dm)
    prob = problem_from_case(dm, rfa=rfa, struct="case")

    rng = np.random.default_rng(0)

    def evaluate():  # a new design each time (OpenMDAO does not rerun a model whose inputs did not change)
        prob.set_val("p_struct", p * (1 + 1e-4 * rng.standard_normal(p.size)))
        prob.run_model()
        prob.compute_totals(of=["q_f", "omega_f"], wrt=["p_struct"])

    prob.run_model()
    n_states = 2 * dm.n + int(rfa.n_states)
    print(f"states: {n_states} (2 x {dm.n} structural + {int(rfa.n_states)} aerodynamic)")
    print(f"one design evaluation with gradients (8 variables): {median_time(evaluate, 5):.3f} s")
    modes = median_time(lambda: design_mode_case(case20, p, gen.DESIGN_MODES), 5)
    print(f"one design cycle's design modes: {modes:.3f} s")
    print(f"their automatic fit: {median_time(lambda: fit_case(dm), 3):.2f} s")
    low = replace(case20, k=gen.K_TABLE)
    fresh = median_time(lambda: state_space(fresh_case(p, gen.N_MODES, low)), 3)
    print(f"one fresh evaluation (six modes, strip tables, automatic fit, flutter): {fresh:.2f} s")
    ref = median_time(lambda: exact(fresh_case(p, N_REF, case20)), 3)
    print(f"one fresh exact evaluation ({N_REF} modes, strip tables, no fit): {ref:.2f} s")


if __name__ == "__main__":
    raise SystemExit(main())
