"""Design study on the ASE typical section with both drivers, writing reports/typical_section/design.md.

    python cases/typical_section/study_design.py

Case ``ase2``: the flap split in two halves on separate actuators, pitch-rate feedback. Design
variables: the outer half's gain and the pitch-stiffness scale ``k_pitch`` (0.9..1.1); the inner
gain is dependent, solved from the lift-per-pitch-rate requirement of the start design (the
section's counterpart of the paper's roll requirement, Eq. 40-41). Objective: the paper's
``J = 0.1/FM + 1/GM_m`` (Eq. 42). Drivers: the paper's steepest descent (initial step 0.01, halved
when J rises) and SLSQP with the requirement as an equality constraint instead of a dependent gain.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import openmdao.api as om  # noqa: E402

from omase.case import load_case, write_atomic_text  # noqa: E402
from omase.om import SteepestDescentDriver, optimise_verified, problem_from_case  # noqa: E402
from omase.om.verified import design_record  # noqa: E402
from omase.outputs import save_png  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
CASE = HERE / "ase2.yaml"
SPEC = dict(
    gains=[("flap_in", "pitch_rate"), ("flap_out", "pitch_rate")],
    dependent="flap_in",
    roll={"r": [-1.0, 0.0]},  # lift (h is positive down) per unit flap deflection
    struct={"k_pitch": {"Ks": [[1, 1]]}},
    struct_bounds=(0.9, 1.1),
    loops=[(0, 0), (1, 0)],
)
OUTPUTS = ("q_f", "omega_f", "FM", "gm_pos_db", "pm_pos_deg", "pm_neg_deg", "roll_moment", "J")


def snapshot(p) -> dict:
    out = {k: np.array(p.get_val(k)).ravel().copy() for k in OUTPUTS}
    out["G"] = np.array(p.get_val("G_closed")).ravel().copy()
    out["p_struct"] = np.array(p.get_val("p_struct")).ravel().copy()
    return out


def run(make_driver, spec, work: Path, label: str):
    """One verified run (optimise - verify - refit): the start and end snapshots, the recorded path of every
    round, the outcome."""
    os.environ.setdefault("OPENMDAO_REPORTS", "0")
    rec = work / f"{label}.sql"
    p0 = problem_from_case(CASE, **spec)
    p0.run_model()
    start = snapshot(p0)
    t0 = time.perf_counter()
    res = optimise_verified(load_case(CASE), make_driver, recorder=rec, **spec)
    end = snapshot(res.problem)
    pts = []
    for r in range(len(res.rounds)):
        f = rec if r == 0 else rec.with_name(f"{rec.stem}.round{r}{rec.suffix}")
        pts += [
            [c.get_val("G")[1, 0], c.get_val("p_struct")[0], c.get_val("J")[0]]
            for c in om.CaseReader(str(f)).get_cases("driver", recurse=False)
        ]
    print(
        f"{label}: J {start['J'][0]:.4f} -> {end['J'][0]:.4f} in {time.perf_counter() - t0:.1f} s "
        f"({len(pts)} recorded points)",
        file=sys.stderr,
    )
    return res, start, end, np.array(pts)


def contour(work: Path, n: int = 11):
    """J over (outer gain, k_pitch) with the dependent inner gain, for the design-path picture."""
    p = problem_from_case(CASE, **SPEC)
    g = np.linspace(-0.02, 0.07, n)
    k = np.linspace(0.9, 1.1, n)
    J = np.zeros((n, n))
    for a, gg in enumerate(g):
        for c, kk in enumerate(k):
            p.set_val("G", np.array([[0.06], [gg]]))
            p.set_val("p_struct", [kk])
            p.run_model()
            J[c, a] = p.get_val("J")[0]
    return g, k, J


def main() -> int:
    out = ROOT / "reports" / "typical_section"
    work = out / "_work"
    work.mkdir(parents=True, exist_ok=True)
    sd_run, s0, s1, sd_path = run(
        lambda: SteepestDescentDriver(maxiter=100, disp=False), SPEC, work, "steepest_descent"
    )
    sq_run, q0, q1, sq_path = run(
        # tol 1e-9 and a 200-iteration guard: a converged optimum (the report shows its KKT residual).
        lambda: om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=200, tol=1e-9, disp=False),
        dict(SPEC, roll_constraint=True),
        work,
        "slsqp",
    )
    print("contour of J ...", file=sys.stderr)
    g, k, J = contour(work)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5))
    cs = a1.contourf(g, k, J, levels=20, cmap="viridis_r")
    fig.colorbar(cs, ax=a1, label="J = 0.1/FM + 1/GM_m")
    a1.plot(sd_path[:, 0], sd_path[:, 1], "o-", color="crimson", ms=3, lw=1, label="steepest descent (all points)")
    a1.plot(
        sq_path[:, 0],
        sq_path[:, 1],
        "s--",
        color="k",
        mfc="white",
        ms=5,
        lw=1,
        label="SLSQP (line-search points beyond the frame omitted)",
    )
    a1.plot(sd_path[0, 0], sd_path[0, 1], "k*", ms=12, label="start")
    a1.set_xlim(g[0], g[-1])
    a1.set_ylim(k[0], k[-1])
    a1.set_xlabel("outer flap gain G_out [rad/(rad/s)]")
    a1.set_ylabel("pitch stiffness scale k_pitch")
    a1.set_title("design path (inner gain dependent: lift requirement held)", wrap=True)
    a1.legend(fontsize=8, loc="upper right")
    a2.plot(np.arange(len(sd_path)), sd_path[:, 2], "o-", color="crimson", ms=3, label="steepest descent")
    a2.plot(np.arange(len(sq_path)), sq_path[:, 2], "s--", color="k", ms=4, label="SLSQP")
    a2.set_xlabel("recorded evaluation")
    a2.set_ylabel("J")
    a2.set_title("objective per evaluation", wrap=True)
    a2.grid(alpha=0.3)
    a2.legend()
    fig.tight_layout()
    save_png(fig, out / "design-path.png")  # atomic: never half a picture
    plt.close(fig)

    caps = {"gm_pos_db": 40.0, "pm_pos_deg": 180.0, "pm_neg_deg": -180.0}  # MarginsComp's no-crossing bounds

    def row(name, key, fmt, i=None):
        cells = []
        for v in (s0, s1, q1):
            x = v[key][i if i is not None else 0]
            if key in caps and i is not None and v["G"][i] == 0.0:
                cells.append("no loop (G = 0)")
                continue
            cells.append("none in range" if key in caps and abs(x - caps[key]) < 1e-9 else format(x, fmt))
        return f"| {name} | " + " | ".join(cells) + " |"

    hist = [e for d in sd_run.drivers for e in d.history]

    def verdict(run) -> str:
        rec = design_record(run.problem, "design", "final", run.verification, run.optimality)
        return "yes" if rec["cleared"] else "NO: " + "; ".join(rec["reasons"][:2])

    def optimal(run) -> str:
        o = run.optimality
        if o is None:
            return "not checked"
        return "yes (KKT < 1e-3)" if o.converged else f"NO ({o.message})"

    vs, vq = sd_run.verification, sq_run.verification

    def exact(v, key):
        if key == "q_f":
            return f"{v.q_f_exact:.1f}" if v.q_f_exact is not None else "none"
        i = 0
        return f"{v.loops[i][key + '_exact']:.3f}" if v.loops and v.loops[i].get(key + "_exact") is not None else "none"

    lines = [
        "# Design study: ASE typical section, both drivers",
        "",
        "Written by `python cases/typical_section/study_design.py`. Case `cases/typical_section/ase2.yaml` (the",
        "ASE section with its flap split in two halves on separate actuators, pitch-rate feedback, q_d = 40 kPa).",
        "Design variables: the outer gain G_out (|G| <= 0.16) and the pitch-stiffness scale k_pitch (0.9..1.1);",
        "the inner gain is dependent and holds the start design's lift per unit pitch rate (Eq. 40-41).",
        "Objective J = 0.1/FM + 1/GM_m (Eq. 42), GM_m the smaller positive gain margin of the two loops.",
        "",
        "| quantity | start | steepest descent | SLSQP (lift as equality constraint) |",
        "|---|---|---|---|",
        row("G_in (dependent) [s]", "G", ".5f", 0),
        row("G_out [s]", "G", ".5f", 1),
        row("k_pitch", "p_struct", ".4f"),
        row("q_f [Pa]", "q_f", ".1f"),
        row("omega_f [rad/s]", "omega_f", ".3f"),
        row("FM", "FM", ".4f"),
        row("GM+ inner loop [dB]", "gm_pos_db", ".3f", 0),
        row("GM+ outer loop [dB]", "gm_pos_db", ".3f", 1),
        row("PM+ inner loop [deg]", "pm_pos_deg", ".2f", 0),
        row("PM- inner loop [deg]", "pm_neg_deg", ".2f", 0),
        row("lift per pitch rate [N s/rad]", "roll_moment", ".2f"),
        row("J", "J", ".4f"),
        f"| exact q_f [Pa] (tabulated Q) | | {exact(vs, 'q_f')} | {exact(vq, 'q_f')} |",
        f"| exact GM+ inner loop [dB] | | {exact(vs, 'gm_pos_db')} | {exact(vq, 'gm_pos_db')} |",
        f"| verified | | {'yes' if sd_run.verified else 'NO'} | {'yes' if sq_run.verified else 'NO'} |",
        f"| cleared (the rule of `omase analyse`) | | {verdict(sd_run)} | {verdict(sq_run)} |",
        f"| first-order optimal (KKT residual, scaled) | | {optimal(sd_run)} | {optimal(sq_run)} |",
        "",
        f"Steepest descent: {len(hist) - 1} evaluations after the start ({sum(1 for h in hist if not h[4])} rejected "
        f"steps, each halving the step), {sd_run.message}. SLSQP: {sq_run.message}; model evaluations "
        f"{sum(d.result.model_evals for d in sq_run.drivers)}, gradient evaluations "
        f"{sum(d.result.deriv_evals for d in sq_run.drivers)}. Each run checked its final design (steepest descent:"
        " every accepted one) against the exact frequency-domain solution; rounds:",
        "",
        *[f"- steepest descent: {x}" for x in sd_run.history_lines()],
        *[f"- SLSQP: {x}" for x in sq_run.history_lines()],
        "",
        "![design path](design-path.png)",
        "",
        f"J falls from {s0['J'][0]:.4f} to {s1['J'][0]:.4f} (steepest descent) and {q1['J'][0]:.4f} (SLSQP):",
        f"q_f from {s0['q_f'][0]:.0f} to {s1['q_f'][0]:.0f} and {q1['q_f'][0]:.0f} Pa, the smaller positive gain",
        f"margin from {min(s0['gm_pos_db']):.2f} to {min(s1['gm_pos_db']):.2f} and {min(q1['gm_pos_db']):.2f} dB,",
        f"and k_pitch from {s0['p_struct'][0]:.3f} to {s1['p_struct'][0]:.3f} and {q1['p_struct'][0]:.3f}. 'none in",
        "range': no crossing within 0.01x..100x gain or +-180 deg phase. Every evaluated point is in the recorder",
        "files (`reports/typical_section/_work/*.sql`, not committed).",
        "",
    ]
    write_atomic_text(out / "design.md", "\n".join(lines))
    print(f"wrote {out / 'design.md'} and {out / 'design-path.png'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
