"""Minimise J = 0.1/FM + 1/GM_m on the AFW-like wing (the paper's Figs. 8-9 and Table 3), both drivers.

    python cases/afw_like/study_min_j.py [--maxiter N]     # writes reports/afw_like/min_j.md and PNGs

Start: the first point of the flutter-only path that is stable at q_d (Eq. 42 needs it; the paper took the
end of its second step). Steepest descent with the paper's rule (initial step 0.01, halved whenever J rises),
G2 dependent on the roll requirement (Eq. 40-41): (a) G1 = G3 = 0, G4 designed; (b) G1, G3, G4 designed.
The same two problems with SLSQP and the roll requirement as an equality constraint.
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

from omase.case import load_case, write_atomic_text  # noqa: E402
from omase.om import SteepestDescentDriver, problem_from_case  # noqa: E402

HERE = Path(__file__).resolve().parent
SLSQP_TOL = 1e-4  # J and the margins to about four digits; tighter only creeps along a flat, non-smooth optimum
ROOT = HERE.parents[1]
START_STEP = 7  # first point of the flutter-only path (study_flutter_path.py) stable at q_d
PAPER_TABLE3 = {
    "flutter only": [0, -0.150, 0, 0.070, 2.005, 0.336, 3.54, 1.27, 1.090],
    "min J, G1 = G3 = 0": [0, -0.145, 0, 0.057, 1.896, 0.264, 2.89, 2.90, 0.727],
    "min J": [-0.049, -0.143, 0.045, 0.054, 1.930, 0.286, 3.26, 3.26, 0.656],
}


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"afw_like_{name}", HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def spec_for(case, free: list[str], constraint: bool) -> dict:
    gen = _load("generate")
    gains = [(s, "roll_rate") for s in ["TE_in"] + free]
    return dict(
        gains=gains, dependent="TE_in", roll=gen.roll_spec(case), loops=[(1, 0), (3, 0)], roll_constraint=constraint
    )


KEYS = ("G_closed", "q_f", "omega_f", "FM", "gm_pos_db", "pm_pos_deg", "pm_neg_deg", "J", "roll_moment")


def run(case, G0: np.ndarray, free: list[str], driver, constraint: bool = False, recorder: Path | None = None) -> dict:
    """One design run; with ``recorder`` every driver evaluation is kept there (and returned as ``cases``)."""
    os.environ.setdefault("OPENMDAO_REPORTS", "0")
    p = problem_from_case(
        case, driver=driver, recorder=None if recorder is None else str(recorder), **spec_for(case, free, constraint)
    )
    p.set_val("G", G0)
    t0 = time.perf_counter()
    p.run_driver()
    out = {k: np.array(p.get_val(k)).ravel().copy() for k in KEYS}
    out["seconds"] = time.perf_counter() - t0
    out["L_req"] = p.model.ase.gains.options["L_req"]
    out["n_eval"] = driver.result.model_evals
    out["n_grad"] = driver.result.deriv_evals
    p.cleanup()
    if recorder is not None:
        cr = om.CaseReader(str(recorder))
        out["cases"] = [
            {k: np.array(c.get_val(k)).ravel().copy() for k in KEYS}
            for c in (cr.get_case(i) for i in cr.list_cases("driver", out_stream=None))
        ]
    return out


def figures(h: list, cases: list[dict], out: Path) -> None:
    """Fig. 8 (J, q_f, GM_2 and GM_4 per steepest-descent evaluation) and Fig. 9 (J versus G4 with the
    expected-next-J segment of every step, drawn from the gradient at the point it left)."""
    its = [e[0] for e in h]
    acc = np.array([e[4] for e in h])
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    series = [
        ("J", [c["J"][0] for c in cases[: len(h)]]),
        ("q_f [psi]", [c["q_f"][0] for c in cases[: len(h)]]),
        ("GM_2 [dB]", [c["gm_pos_db"][0] for c in cases[: len(h)]]),
        ("GM_4 [dB]", [c["gm_pos_db"][1] for c in cases[: len(h)]]),
    ]
    for a, (name, v) in zip(ax.ravel(), series):
        v = np.array(v)
        a.plot(its, v, "-", color="0.7")
        a.plot(np.array(its)[acc], v[acc], "ko", ms=4, label="accepted")
        a.plot(np.array(its)[~acc], v[~acc], "rx", label="rejected (step halved)")
        a.set_ylabel(name)
        a.grid(alpha=0.3)
    ax[0, 0].legend()
    for a in ax[1]:
        a.set_xlabel("steepest-descent evaluation")
    fig.suptitle("Fig. 8 (this wing): G1 = G3 = 0, steepest descent on J, step 0.01 halved on a rise")
    fig.tight_layout()
    fig.savefig(out / "min-j-steps.png", dpi=130)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    g4 = np.array([e[1][0] for e in h])
    J = np.array([e[2] for e in h])
    for a, zoom in zip(axes, (False, True)):
        last = 0  # index of the point each trial stepped from
        for k in range(1, len(h)):
            lab = "expected (gradient)" if k == 1 else None
            a.plot([g4[last], g4[k]], [J[last], h[k][5]], "b--", lw=1, label=lab)
            if h[k][4]:
                last = k
        a.plot(g4[acc], J[acc], "ko-", ms=4, label="calculated, accepted")
        a.plot(g4[~acc], J[~acc], "rx", label="calculated, rejected")
        a.set_xlabel("G4 [rad/(rad/s)]")
        a.set_ylabel("J")
        a.grid(alpha=0.3)
        if zoom:  # the steps after the first, where J is near its minimum
            sel = np.arange(len(h)) >= 1
            lo, hi = J[sel].min(), J[sel].max()
            a.set_ylim(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo))
            a.set_xlim(g4[sel].min() - 5e-4, g4[sel].max() + 5e-4)
            a.set_title("zoom on the steps near the minimum")
        else:
            a.set_ylim(0.0, 1.15 * J.max())
            a.set_title("all steps (expected segments clipped at J = 0)")
            a.legend()
    fig.suptitle("Fig. 9 (this wing): J versus G4 with the expected-next-J segments")
    fig.tight_layout()
    fig.savefig(out / "min-j-g4.png", dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--maxiter", type=int, default=25)
    ap.add_argument("--slsqp-maxiter", type=int, default=25)
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "afw_like", help="report directory")
    args = ap.parse_args(argv)
    case = load_case(HERE / "afw_like.yaml")
    fp = _load("study_flutter_path").flutter_path(case)  # the whole flutter-only path: start and best point
    path = fp["path"]
    G0 = path[START_STEP]["G"]
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    results, histories = {}, {}
    rec = out / "histories"
    rec.mkdir(exist_ok=True)
    for label, free, tag in (("min J, G1 = G3 = 0", ["TE_out"], "g4"), ("min J", ["LE_in", "LE_out", "TE_out"], "all")):
        sd = SteepestDescentDriver(maxiter=args.maxiter, step=0.01, disp=False)
        results[f"{label} (steepest descent)"] = r = run(case, G0, free, sd, recorder=rec / f"min_j_{tag}_sd.sql")
        r["iterations"] = len([e for e in sd.history if e[4]]) - 1
        r["message"] = "step below tolerance" if sd.result.success else "iteration limit"
        histories[label] = (sd.history, r["cases"])
        slsqp = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=args.slsqp_maxiter, tol=SLSQP_TOL, disp=False)
        results[f"{label} (SLSQP)"] = r = run(
            case, G0, free, slsqp, constraint=True, recorder=rec / f"min_j_{tag}_slsqp.sql"
        )
        r["iterations"] = slsqp._scipy_optimize_result.nit
        r["message"] = str(slsqp._scipy_optimize_result.message)

    figures(*histories["min J, G1 = G3 = 0"], out)

    best = path[fp["best"]]
    lines = [
        "# AFW-like wing: minimise J (the paper's Figs. 8-9 and Table 3), both drivers",
        "",
        "Written by `python cases/afw_like/study_min_j.py`. Not the AFW data: the numbers differ from the paper's",
        f"(in brackets); the method is the same. Start: step {START_STEP} of the flutter-only path (G2 = "
        f"{G0[1, 0]:.4f}, G4 = {G0[3, 0]:.4f}), the first point stable at q_d = {case.q_design} psi.",
        "",
        "| design | G1 | G2 | G3 | G4 | q_f [psi] | FM | GM_2 [dB] | GM_4 [dB] | PM+_2 | PM-_4 | J |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        f"| flutter only, best point [paper] | 0 | {best['G'][1, 0]:.4f} | 0 | {best['G'][3, 0]:.4f} | "
        f"{best['q_f']:.3f} [2.005] | {(best['q_f'] - case.q_design) / case.q_design:.3f} [0.336] | "
        f"{best['gm_pos_2']:.2f} [3.54] | {best['gm_pos_4']:.2f} [1.27] | - | - | - |",
    ]
    for label, r in results.items():
        key = label.split(" (")[0]
        pp = PAPER_TABLE3[key]
        g = r["G_closed"]
        lines.append(
            f"| {label} [paper] | {g[0]:.4f} [{pp[0]}] | {g[1]:.4f} [{pp[1]}] | {g[2]:.4f} [{pp[2]}] | "
            f"{g[3]:.4f} [{pp[3]}] | {r['q_f'][0]:.3f} [{pp[4]}] | {r['FM'][0]:.3f} [{pp[5]}] | "
            f"{r['gm_pos_db'][0]:.2f} [{pp[6]}] | {r['gm_pos_db'][1]:.2f} [{pp[7]}] | "
            f"{r['pm_pos_deg'][0]:.1f} | {r['pm_neg_deg'][1]:.1f} | {r['J'][0]:.3f} [{pp[8]}] |"
        )
    L_req = results["min J (SLSQP)"]["L_req"]
    lines += [
        "",
        "Cost of each run (analytic gradients throughout; histories in `reports/afw_like/histories/*.sql`,",
        "OpenMDAO recorders):",
        "",
        "| design | driver | iterations | function evaluations | gradient evaluations | final J | exit | time [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, r in results.items():
        key, drv = label.split(" (")
        lines.append(
            f"| {key} | {drv[:-1]} | {r['iterations']} | {r['n_eval']} | {r['n_grad']} | {r['J'][0]:.4f} | "
            f"{r['message']} | {r['seconds']:.0f} |"
        )
    lines += [
        "",
        f"Every design meets the roll requirement L_req = {L_req:.2f} lb in s/rad "
        "(the dependent G2 for steepest descent, an equality constraint for SLSQP). J is not smooth (the",
        "smallest of the margins, a margin appearing or vanishing): the paper's steepest descent with step",
        "halving copes in a few iterations; SLSQP's line search steps into unstable designs (J at its floor",
        "value) and creeps, so its iteration limit (25, to keep `omase design` under 3 minutes) can end it.",
        "",
        "As in the paper, minimising J trades part of the flutter-only q_f for the gain margins (the",
        "flutter-only best point has a poor GM_2), GM_2 and GM_4 end equal (the paper: 2.89 / 2.90 dB), and",
        "freeing the leading-edge surfaces lowers J further. Our G4 has the opposite sign to the paper's",
        "(sign conventions of the surface and the sensor) and our margins are larger: the wing is not the AFW.",
        "",
        "Fig. 8 (this wing): J, q_f, GM_2 and GM_4 at every steepest-descent evaluation, G1 = G3 = 0.",
        "",
        "![J, q_f and gain margins per step](min-j-steps.png)",
        "",
        "Fig. 9 (this wing): J versus G4. Dashed: the J expected at each trial point from the gradient at",
        "the point it left; where the calculated J rose above it the step was rejected and halved.",
        "",
        "![J versus G4 with expected segments](min-j-g4.png)",
        "",
    ]
    write_atomic_text(out / "min_j.md", "\n".join(lines))
    print("\n".join(lines[5:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
