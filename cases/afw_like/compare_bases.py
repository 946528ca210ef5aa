"""Which fixed modal basis keeps Eq. 25-26 right away from the baseline: the measurements behind docs/structure.md.

    python cases/afw_like/compare_bases.py [--out reports/afw_like]   # writes bases.md (about a minute)

Candidate bases of the AFW-like wing's FE beam, each used as the structural design path does (Ms, Ks of the
modified FE model projected on the fixed basis, Eq. 25-26, one set of doublet-lattice GAFs of the basis): the
baseline's own modes (6 and 20), fictitious-mass modes (Karpel and Raveh: modes of the baseline with large masses
at the bending dofs, where the gauges change the structure) and the multi-design basis (omase.structure.basis:
the modes of the baseline and of designs at the bounds). Each is compared with a fresh modal analysis of the FE
model at test designs across the design box: the natural frequencies (Rayleigh-Ritz against the FE
eigen-solution) and the lowest instability of the exact frequency-domain solution on each basis's own tables
against that of N_REF fresh modes on theirs, at the start law's gains (no fit anywhere: the basis alone is measured).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from omase.aero.dlm import dlm_gaf, trapezoid_grid
from omase.case import Actuator, Sensor, write_atomic_text
from omase.gaf import GAF
from omase.stability.frequency_domain import FDSystem, exact_flutter
from omase.structure.beam import assemble, interpolate, modal_analysis
from omase.structure.modification import modified_matrices

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.append(str(HERE))  # generate.py, beside this script
import generate as gen  # noqa: E402

# Test designs: the box's corners and mixed corners, random interior points (seeded), both far from the baseline.
RNG_SEED, N_RANDOM = 0, 6
FM_SCALE = 10.0  # fictitious masses: 10 x the baseline's diagonal mass at every bending dof
N_REF = 24  # fresh modes of the reference (its lowest instability moves < 0.2 % from 12 to 30 modes)


def test_designs() -> dict[str, np.ndarray]:
    out = {
        "all gauges 0.5": np.array([0.5] * gen.ZONES + [0.0]),
        "all gauges 2, balance mass": np.array([2.0] * gen.ZONES + [1.0]),
        "gauges 2, 0.5, 2, 0.5, balance mass": np.array([2.0, 0.5, 2.0, 0.5, 1.0]),
        "gauges 0.5, 2, 0.5, 2": np.array([0.5, 2.0, 0.5, 2.0, 0.0]),
    }
    rng = np.random.default_rng(RNG_SEED)
    for i in range(N_RANDOM):
        out[f"random {i + 1}"] = np.r_[rng.uniform(0.5, 2.0, gen.ZONES), rng.uniform(0.0, 1.0)]
    return out


def bases() -> dict[str, np.ndarray]:
    bm = gen.beam()
    K, M, _ = assemble(bm)
    f = bm.free_dofs()
    out = {f"baseline modes ({n})": modal_analysis(bm, n).phi for n in (6, 20)}
    fm = np.zeros(bm.n_dof)
    bend = f[f % 3 == 0]
    fm[bend] = FM_SCALE * np.diag(M)[bend]
    w2, v = sla.eigh(K[np.ix_(f, f)], (M + np.diag(fm))[np.ix_(f, f)])
    phi = np.zeros((bm.n_dof, 20))
    phi[f] = v[:, :20]
    out["fictitious-mass modes (20)"] = phi
    for n in (12, 16, 20):
        out[f"multi-design basis ({n})"] = gen.design_basis(n).Psi
    return out


GRID = trapezoid_grid(gen.SPAN, gen.C_ROOT, gen.C_TIP, gen.X_LE_TIP, 8, 20, hinges=[0.15, 0.75])


def exact_system(phi: np.ndarray, Ms: np.ndarray, Ks: np.ndarray, G: np.ndarray) -> FDSystem:
    """The exact system on a basis: its DLM tables (to k = 2.5), modal damping of its own modes at the design."""
    n = phi.shape[1]
    Q = dlm_gaf(GRID, gen.mode_function(gen.beam(), phi), gen.K_TABLE_HIGH, gen.B, gen.MACH, False, HERE / ".dlm-cache")
    w2, X = sla.eigh(Ks, Ms)
    Bs = Ms @ X @ np.diag(2 * gen.ZETA * np.sqrt(np.maximum(w2, 0.0))) @ X.T @ Ms
    gy = interpolate(gen.beam(), phi, gen.SENSOR_Y)
    actuators = [Actuator(surface[0], **gen.ACTUATOR) for surface in gen.SURFACES]
    sensor = Sensor("roll_rate", "rate", gy["slope"], {"y": gen.SENSOR_Y}, {"y": gy["dslope_dy"]})
    gaf = GAF(gen.K_TABLE_HIGH, Q[:, :n, :])
    return FDSystem(Ms, Ks, Bs, np.zeros((n, 4)), gaf, gen.B, gen.V, actuators, [0, 1, 2, 3], [sensor], G)


def lowest(sysx: FDSystem) -> float | None:
    ex = exact_flutter(sysx, gen.Q_MAX)
    return min((q for q in (ex.q_f, ex.divergence_q) if q is not None), default=None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE.parents[1] / "reports" / "afw_like", help="report folder")
    args = ap.parse_args(argv)
    G = np.array([[0.0], [gen.G2_START], [0.0], [0.0]])
    designs = test_designs()
    fresh = {}
    for name, p in designs.items():
        bm = gen.fe_beam(p)
        md = modal_analysis(bm, N_REF)
        K, M, _ = assemble(bm)
        fresh[name] = (md.omega[1:6], lowest(exact_system(md.phi, md.phi.T @ M @ md.phi, md.phi.T @ K @ md.phi, G)))
    rows, lows = [], {}
    for bname, phi in bases().items():
        zb = gen.structural_basis(phi)[0]
        f_err, q_err = [], []
        for name, p in designs.items():
            Ms, Ks, _ = modified_matrices(zb, p)
            w = np.sqrt(np.maximum(sla.eigh(Ks, Ms, eigvals_only=True)[1:6], 0.0))
            f_err.append(float(np.max(np.abs(w / fresh[name][0] - 1))))
            q, q_ref = lowest(exact_system(phi, Ms, Ks, G)), fresh[name][1]
            q_err.append(np.inf if (q is None) != (q_ref is None) else 0.0 if q is None else abs(q / q_ref - 1))
            lows.setdefault(name, {})[bname] = q
        rows.append((bname, phi.shape[1], f_err, q_err))
    lines = [
        "# AFW-like wing: which fixed modal basis follows the structure",
        "",
        "Written by `python cases/afw_like/compare_bases.py`. Each basis is used as the structural design path uses",
        "it (Eq. 25-26: the modified FE model's Ms, Ks projected on the fixed basis; one set of DLM GAFs of the basis)",
        f"at {len(designs)} test designs across the box (gauges 0.5..2, balance mass 0..1: its corners and "
        f"{N_RANDOM} random points), at the start law's gains (G2 = {gen.G2_START}). Frequencies: the five elastic",
        "natural frequencies against the FE eigen-solution at the design. Lowest instability: the exact",
        f"frequency-domain solution on the basis's own tables against {N_REF} fresh modes on theirs (no fit anywhere).",
        "",
        "| basis | vectors | largest frequency error | median frequency error | largest error in the lowest "
        "instability | median |",
        "|---|---|---|---|---|---|",
    ]
    for bname, n, fe, qe in rows:
        lines.append(
            f"| {bname} | {n} | {100 * max(fe):.2f} % | {100 * float(np.median(fe)):.2f} % | "
            f"{100 * max(qe):.2f} % | {100 * float(np.median(qe)):.2f} % |"
        )
    names = [r[0] for r in rows]
    lines += [
        "",
        "Lowest instability [psi] at each test design (gauges of zones 1-4, balance mass scale), exact:",
        "",
        f"| design | p | {N_REF} fresh modes | " + " | ".join(names) + " |",
        "|---|---|---|" + "---|" * len(names),
    ]
    for name, p in designs.items():
        cells = [fresh[name][1]] + [lows[name][b] for b in names]
        lines.append(
            f"| {name} | {', '.join(f'{x:.3f}' for x in p)} | "
            + " | ".join("none" if q is None else f"{q:.4f}" for q in cells)
            + " |"
        )
    lines.append("")
    args.out.mkdir(parents=True, exist_ok=True)
    write_atomic_text(args.out / "bases.md", "\n".join(lines))
    print("\n".join(lines[9 : 10 + len(rows) + 1]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
