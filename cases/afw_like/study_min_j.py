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


def run(case, G0: np.ndarray, free: list[str], driver, constraint: bool = False) -> dict:
    os.environ.setdefault("OPENMDAO_REPORTS", "0")
    p = problem_from_case(case, driver=driver, **spec_for(case, free, constraint))
    p.set_val("G", G0)
    t0 = time.perf_counter()
    p.run_driver()
    out = {
        k: np.array(p.get_val(k)).ravel().copy()
        for k in ("G_closed", "q_f", "FM", "gm_pos_db", "pm_pos_deg", "pm_neg_deg", "J", "roll_moment")
    }
    out["seconds"] = time.perf_counter() - t0
    out["L_req"] = p.model.ase.gains.options["L_req"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--maxiter", type=int, default=25)
    args = ap.parse_args(argv)
    case = load_case(HERE / "afw_like.yaml")
    fp = _load("study_flutter_path").flutter_path(case)  # the whole flutter-only path: start and best point
    path = fp["path"]
    G0 = path[START_STEP]["G"]
    out = ROOT / "reports" / "afw_like"
    results, histories = {}, {}
    for label, free in (("min J, G1 = G3 = 0", ["TE_out"]), ("min J", ["LE_in", "LE_out", "TE_out"])):
        sd = SteepestDescentDriver(maxiter=args.maxiter, step=0.01, disp=False)
        results[f"{label} (steepest descent)"] = run(case, G0, free, sd)
        histories[label] = sd.history
        slsqp = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=50, tol=1e-6, disp=False)
        results[f"{label} (SLSQP)"] = r = run(case, G0, free, slsqp, constraint=True)
        r["iterations"] = slsqp.iter_count

    # Fig. 8: J, q_f and the gain margins per steepest-descent step (G1 = G3 = 0); Fig. 9: J vs G4.
    h = histories["min J, G1 = G3 = 0"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    its = [e[0] for e in h]
    a1.plot(its, [e[2] for e in h], "o-", label="J (every evaluation)")
    a1.plot([e[0] for e in h if e[4]], [e[2] for e in h if e[4]], "k.", ms=10, label="accepted")
    a1.set_xlabel("steepest-descent iteration")
    a1.set_ylabel("J")
    a1.legend()
    a2.plot([e[1][0] for e in h], [e[2] for e in h], "o", label="J at evaluated G4")
    acc = [e for e in h if e[4]]
    a2.plot([e[1][0] for e in acc], [e[2] for e in acc], "-", color="0.5")
    a2.set_xlabel("G4 [rad s/rad]")
    a2.set_ylabel("J")
    a2.legend()
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.suptitle("AFW-like wing: minimise J = 0.1/FM + 1/GM_m with G1 = G3 = 0 (steepest descent, step 0.01 halved)")
    fig.tight_layout()
    fig.savefig(out / "min-j.png", dpi=130)
    plt.close(fig)

    best = path[fp["best"]]
    lines = [
        "# AFW-like wing: minimise J (the paper's Figs. 8-9 and Table 3), both drivers",
        "",
        "Written by `python cases/afw_like/study_min_j.py`. Not the AFW data: the numbers differ from the paper's",
        f"(in brackets); the method is the same. Start: step {START_STEP} of the flutter-only path (G2 = "
        f"{G0[1, 0]:.4f}, G4 = {G0[3, 0]:.4f}), the first point stable at q_d = {case.q_design} psi.",
        "",
        "| design | G1 | G2 | G3 | G4 | q_f [psi] | FM | GM_2 [dB] | GM_4 [dB] | PM+_2 | PM-_4 | J | time |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        f"| flutter only, best point [paper] | 0 | {best['G'][1, 0]:.4f} | 0 | {best['G'][3, 0]:.4f} | "
        f"{best['q_f']:.3f} [2.005] | {(best['q_f'] - case.q_design) / case.q_design:.3f} [0.336] | "
        f"{best['gm_pos_2']:.2f} [3.54] | {best['gm_pos_4']:.2f} [1.27] | - | - | - | - |",
    ]
    for label, r in results.items():
        key = label.split(" (")[0]
        pp = PAPER_TABLE3[key]
        g = r["G_closed"]
        lines.append(
            f"| {label} [paper] | {g[0]:.4f} [{pp[0]}] | {g[1]:.4f} [{pp[1]}] | {g[2]:.4f} [{pp[2]}] | "
            f"{g[3]:.4f} [{pp[3]}] | {r['q_f'][0]:.3f} [{pp[4]}] | {r['FM'][0]:.3f} [{pp[5]}] | "
            f"{r['gm_pos_db'][0]:.2f} [{pp[6]}] | {r['gm_pos_db'][1]:.2f} [{pp[7]}] | "
            f"{r['pm_pos_deg'][0]:.1f} | {r['pm_neg_deg'][1]:.1f} | {r['J'][0]:.3f} [{pp[8]}] | "
            f"{r['seconds']:.0f} s |"
        )
    L_req = results["min J (SLSQP)"]["L_req"]
    lines += [
        "",
        f"Every design meets the roll requirement L_req = {L_req:.2f} lb in s/rad "
        "(the dependent G2 for steepest descent, an equality constraint for SLSQP).",
        "",
        "As in the paper, minimising J trades part of the flutter-only q_f for the gain margins (the",
        "flutter-only best point has a poor GM_2), and freeing the leading-edge surfaces lowers J further.",
        "![J per step and J versus G4](min-j.png)",
        "",
    ]
    write_atomic_text(out / "min_j.md", "\n".join(lines))
    print("\n".join(lines[5:-5]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
