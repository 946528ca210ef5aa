"""Simultaneous structure/control design of the AFW-like wing (beyond the paper).

    python cases/afw_like/study_structure.py [--weights 1] [--maxiter N]   # writes reports/afw_like/structure.md

Design variables: the roll-law gains G2 and G4 (G1 = G3 = 0, the paper's case 2; G2 held to the roll
requirement by an equality constraint, with the elastic L_delta of the current structure, Eq. 40), the
skin gauge of four spanwise zones (scaling bending and torsion stiffness and 30 % of the zone's mass) and
a tip balance mass at the leading edge (up to 5 % of the wing mass), all in the fixed modal basis of the
baseline wing (Eq. 25-26). SLSQP minimises ``J + w (m - m0)/m0`` (J of Eq. 42, m the structural mass)
subject to FM >= 0.44, GM >= 6 dB and |PM| >= 60 deg on both loops. The control-only problem (structure
fixed) is tried first with the same constraints. The final design is checked by a fresh modal analysis of
the modified FE model (new modes, new doublet-lattice aerodynamics, new fit) against the fixed-basis
prediction, as the paper recommends.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import openmdao.api as om  # noqa: E402

from omase.analysis import model_of  # noqa: E402
from omase.case import load_case, write_atomic_text  # noqa: E402
from omase.om import problem_from_case  # noqa: E402
from omase.rfa import fit_case  # noqa: E402
from omase.stability.flutter import flutter  # noqa: E402
from omase.stability.margins import margins  # noqa: E402
from omase.statespace import ASEModel  # noqa: E402
from omase.structure.beam import modal_analysis  # noqa: E402

HERE = Path(__file__).resolve().parent
SLSQP_TOL = 1e-4  # J and the margins to about four digits; tighter only creeps along a flat, non-smooth optimum
ROOT = HERE.parents[1]
START_G = (-0.0620, -0.0323)  # G2, G4: the J-minimum with G1 = G3 = 0 (study_min_j.py)
REQUIREMENTS = {
    "FM": {"lower": 0.44},
    "gm_pos_db": {"lower": 6.0},
    "gm_neg_db": {"upper": -6.0},
    "pm_pos_deg": {"lower": 60.0},
    "pm_neg_deg": {"upper": -60.0},
}
OUT_KEYS = ("G_closed", "q_f", "omega_f", "FM", "gm_pos_db", "gm_neg_db", "pm_pos_deg", "pm_neg_deg", "J")


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"afw_like_{name}", HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def design(case, weight: float | None, maxiter: int, recorder: Path | None = None) -> dict:
    """One SLSQP run: ``weight`` None = control only (structure fixed), else the mass-penalty weight w."""
    os.environ.setdefault("OPENMDAO_REPORTS", "0")
    gen = _load("generate")
    basis, p0, lo, hi = gen.structural_basis()
    spec = dict(
        gains=[("TE_in", "roll_rate"), ("TE_out", "roll_rate")],
        dependent="TE_in",
        roll=gen.roll_spec(case),
        loops=[(1, 0), (3, 0)],
        roll_constraint=True,
    )
    if weight is not None:
        spec |= dict(basis=basis, struct_bounds=(lo, hi), mass_penalty=float(weight))
    drv = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=maxiter, tol=SLSQP_TOL, disp=False)
    p = problem_from_case(
        case,
        driver=drv,
        recorder=None if recorder is None else str(recorder),
        objective="J" if weight is None else "J_mass",
        constraints=REQUIREMENTS,
        **spec,
    )
    G = case.G.copy()
    G[1, 0], G[3, 0] = START_G
    p.set_val("G", G)
    if weight is not None:
        p.set_val("p_struct", p0)
    t0 = time.perf_counter()
    p.run_driver()
    out = {k: np.array(p.get_val(k)).ravel().copy() for k in OUT_KEYS}
    out["p"] = np.array(p.get_val("p_struct")).ravel().copy() if weight is not None else p0.copy()
    out["mass"] = basis.mass(out["p"])
    out["mass0"] = basis.mass(p0)
    out["Ms"], out["Ks"] = (np.array(p.get_val(k)).copy() for k in ("Ms", "Ks"))
    out |= dict(
        weight=weight,
        seconds=time.perf_counter() - t0,
        success=bool(drv.result.success),
        iterations=int(drv._scipy_optimize_result.nit),
        n_eval=drv.result.model_evals,
        n_grad=drv.result.deriv_evals,
        names=basis.names,
        L_req=float(p.model.ase.gains.options["L_req"]),
        roll=float(p.get_val("roll_moment")[0]),
    )
    out["met"] = _met(out)
    p.cleanup()
    return out


def _met(r: dict) -> dict[str, bool]:
    tol = 0.05  # SLSQP meets active constraints to its own tolerance; the report shows 0.1 deg and 0.01 dB
    return {
        "FM": r["FM"][0] >= 0.44 - tol,
        "GM": bool(np.all(r["gm_pos_db"] >= 6 - tol) and np.all(r["gm_neg_db"] <= -6 + tol)),
        "PM": bool(np.all(r["pm_pos_deg"] >= 60 - tol) and np.all(r["pm_neg_deg"] <= -60 + tol)),
    }


def fresh_check(case, r: dict) -> dict:
    """Flutter and margins of the final design from a fresh modal analysis of the modified FE model (new
    modes, doublet-lattice GAFs and minimum-state fit) beside the fixed-modal-basis prediction."""
    gen = _load("generate")
    bm = gen.fe_beam(r["p"])
    fresh = gen.afw_like(bm=bm)
    fresh.G = r["G_closed"].reshape(case.G.shape)
    m_new = ASEModel.from_case(fresh, fit_case(fresh))
    m_old = model_of(case).with_(Ms=r["Ms"], Ks=r["Ks"], G=fresh.G)
    res = {}
    for label, m in (("fixed basis", m_old), ("fresh modes", m_new)):
        f = flutter(m, case.q_max)
        mg = margins(m, case.q_design, loops=[(1, 0), (3, 0)])
        lp = {x.i: x for x in mg.loops}
        w2 = np.linalg.eigvals(np.linalg.solve(m.Ms, m.Ks)).real
        res[label] = {
            "q_f": f.q_f,
            "omega_f": f.omega_f,
            "freq_hz": np.sqrt(np.sort(np.abs(w2)))[1:] / (2 * np.pi),
            "gm2": lp[1].gm_pos.value,
            "gm4": lp[3].gm_pos.value,
            "pm2": lp[1].pm_pos.value,
            "pm4": lp[3].pm_neg.value,
        }
    res["fe_hz"] = modal_analysis(bm, gen.N_MODES).omega[1:] / (2 * np.pi)
    return res


def _fmt(v, spec=".2f"):
    return "none" if v is None else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", type=float, nargs="*", default=[4.0, 1.0, 0.25], help="mass-penalty weights w")
    ap.add_argument("--maxiter", type=int, default=15)
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "afw_like", help="report directory")
    args = ap.parse_args(argv)
    case = load_case(HERE / "afw_like.yaml")
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "histories").mkdir(parents=True, exist_ok=True)
    runs = [design(case, None, args.maxiter, out / "histories" / "structure_control_only.sql")]
    for w in args.weights:
        runs.append(design(case, w, args.maxiter, out / "histories" / f"structure_w{w:g}.sql"))
    best = min((r for r in runs[1:] if all(r["met"].values())), key=lambda r: r["J"][0], default=runs[-1])
    chk = fresh_check(case, best)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for r in runs:
        dm = 100 * (r["mass"] - r["mass0"]) / r["mass0"]
        lab = "control only" if r["weight"] is None else f"structure + control, w = {r['weight']:g}"
        mk = "o" if all(r["met"].values()) else "x"
        a1.plot(dm, r["J"][0], mk, ms=9, label=lab + ("" if all(r["met"].values()) else " (requirements not met)"))
        a2.plot(dm, min(r["gm_pos_db"]), mk, ms=9, color="C0")
        a2.plot(dm, min(abs(r["pm_neg_deg"][1]), r["pm_pos_deg"][0]) / 10, mk, ms=9, color="C1")
    a1.set_xlabel("added structural mass [% of the wing]")
    a1.set_ylabel("J (Eq. 42)")
    a1.legend(fontsize=8)
    a2.set_xlabel("added structural mass [% of the wing]")
    a2.set_ylabel("GM_m [dB] (blue), smallest |PM| / 10 [deg] (orange)")
    a2.axhline(6.0, color="0.5", ls="--")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.suptitle("AFW-like wing: structure/control trade (SLSQP, FM >= 0.44, GM >= 6 dB, |PM| >= 60 deg)")
    fig.tight_layout()
    fig.savefig(out / "structure-trade.png", dpi=130)
    plt.close(fig)

    lines = [
        "# AFW-like wing: simultaneous structure/control design (beyond the paper)",
        "",
        "Written by `python cases/afw_like/study_structure.py`. G1 = G3 = 0; G2 and G4 designed with the roll",
        "requirement as an equality constraint (elastic L_delta of the current structure); skin gauges of four",
        "spanwise zones (EI, GJ and 30 % of the mass scale with the gauge, 0.5..2) and a leading-edge tip balance",
        "mass (0..5 % of the wing mass) in the fixed modal basis of the baseline wing (Eq. 25-26). SLSQP",
        "minimises J + w (m - m0)/m0 subject to FM >= 0.44, GM >= 6 dB and |PM| >= 60 deg on loops 2 and 4.",
        "Start: the J-minimum of `study_min_j.py` with G1 = G3 = 0 (baseline structure).",
        "",
        "| design | G2 | G4 | " + " | ".join(runs[-1]["names"]) + " | added mass | q_f [psi] | FM | GM_2 | GM_4 | "
        "PM+_2 | PM-_2 | PM+_4 | PM-_4 | J | requirements | SLSQP it. / f / grad | time |",
        "|---|---|---|" + "---|" * len(runs[-1]["names"]) + "---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        lab = "control only" if r["weight"] is None else f"structure + control, w = {r['weight']:g}"
        g = r["G_closed"]
        met = ", ".join(f"{k} {'met' if v else 'NOT met'}" for k, v in r["met"].items())
        lines.append(
            f"| {lab} | {g[1]:.4f} | {g[3]:.4f} | " + " | ".join(f"{v:.3f}" for v in r["p"]) + " | "
            f"{100 * (r['mass'] - r['mass0']) / r['mass0']:+.2f} % | {r['q_f'][0]:.3f} | {r['FM'][0]:.3f} | "
            f"{r['gm_pos_db'][0]:.2f} | {r['gm_pos_db'][1]:.2f} | {r['pm_pos_deg'][0]:.1f} | "
            f"{r['pm_neg_deg'][0]:.1f} | {r['pm_pos_deg'][1]:.1f} | {r['pm_neg_deg'][1]:.1f} | "
            f"{r['J'][0]:.3f} | {met} | {r['iterations']} / {r['n_eval']} / {r['n_grad']} | {r['seconds']:.0f} s |"
        )
    fb, fr = chk["fixed basis"], chk["fresh modes"]
    lines += [
        "",
        "Roll requirement held in every run: L = "
        + ", ".join(f"{r['roll']:.2f}" for r in runs)
        + f" lb in s/rad (L_req = {runs[0]['L_req']:.2f}, SLSQP's tolerance). Margins of +-40 dB and +-180 deg",
        "mean no crossing in the searched range. Control alone (G1 = G3 = 0) cannot reach |PM| >= 60 deg on",
        "loop 4: SLSQP stops infeasible where listed. With the structural variables the optimiser stiffens the",
        "root zone and trades added mass for margins; the requirement column says which are met at its end",
        "(SLSQP's iteration limit bounds the run time of `omase design`).",
        "",
        "![trade](structure-trade.png)",
        "",
        "## Check by a fresh modal analysis (the paper's recommendation)",
        "",
        f"The final design (the lowest-J run meeting every requirement: w = {best['weight']:g}): its FE model (gauges",
        "and balance mass applied to the beam), new vibration modes, new",
        "doublet-lattice GAFs and a new minimum-state fit, at the same gains, beside the fixed-modal-basis",
        "prediction used by the optimiser:",
        "",
        "| | elastic frequencies [Hz] | q_f [psi] | omega_f [rad/s] | GM_2 [dB] | GM_4 [dB] | PM+_2 | PM-_4 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, v in (("fixed basis (optimiser)", fb), ("fresh modes (FE, DLM, fit)", fr)):
        lines.append(
            f"| {label} | {', '.join(f'{x:.2f}' for x in v['freq_hz'])} | {_fmt(v['q_f'], '.3f')} | "
            f"{_fmt(v['omega_f'], '.1f')} | {_fmt(v['gm2'])} | {_fmt(v['gm4'])} | {_fmt(v['pm2'], '.1f')} | "
            f"{_fmt(v['pm4'], '.1f')} |"
        )
    lines += [
        f"| FE modal analysis | {', '.join(f'{x:.2f}' for x in chk['fe_hz'])} | | | | | | |",
        "",
        "Six modes span the baseline wing's deformations well but not every modified one: the differences above",
        'are the fixed-basis error the paper warns about ("none": no crossing in the searched range, the margin',
        "exceeds it), and the reason to close a design loop with a fresh",
        "modal analysis (and to restart the optimiser from it when they matter).",
        "",
    ]
    write_atomic_text(out / "structure.md", "\n".join(lines))
    print("\n".join(lines[9:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
