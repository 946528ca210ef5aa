"""The AFW-like roll-rate loops through a structural notch and a second-order roll-off, the gains and the filter
designed together (omase.control_law), against the static-gain design.

    python cases/afw_like/study_filter.py     # writes reports/afw_like/filter.md and filter.png

Both trailing-edge loops (TE_in <- roll_rate, TE_out <- roll_rate; G1 = G3 = 0 as in the paper's first minimum-J
design) get ``notch(omega_1, 0.1, 0.5) * lowpass2(250 rad/s, 0.7)``, the notch at the first elastic mode. Three
SLSQP runs of the paper's J = 0.1/FM + 1/GM_m, the roll requirement as an equality constraint (G2 from it),
each an optimise - verify - refit loop: (a) static gains, (b) the same with the filters held, (c) the gains and
all ten filter parameters together (within 0.5x..2x of the start). Reported with the exact values of the
tabulated doublet-lattice Q(ik): flutter, gain and phase margins, disk margins (each loop and both at once), and
what the filters cost the roll response (their phase lag at the roll mode, the closed-loop roll root).
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np

from omase.control_law import Block, ControlLaw, Loop
from omase.om.verified import design_model, design_record
from omase.stability.damping import lowest_elastic_frequency
from omase.stability.disk import disk_analysis
from omase.verification import check_disk, tolerance_of

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.append(str(Path(__file__).resolve().parent))  # study_frame.py, beside this script
import study_frame as frame  # noqa: E402

LOWPASS = {"omega": 250.0, "zeta": 0.7}  # above the flutter frequencies (184-214 rad/s), below the actuators'
NOTCH_DAMPING = {"zeta_zero": 0.1, "zeta_pole": 0.5}
# The joint run has 12 variables (2 gains, 10 filter parameters): one round of up to 150 SLSQP iterations (it
# stops by itself after about 110) reached J 0.292 (filter.md) where rounds of 30 reached 0.389 in one round (with
# the FM bound) or 0.301 in four (without it): each refit round restarted the quasi-Newton model.
MAXITER_JOINT = 150
ROLL_OMEGA = 2 * np.pi  # rad/s: the roll response's band (1 Hz) where the filters' phase lag is read


def first_elastic_frequency(case) -> float:
    return lowest_elastic_frequency(case.Ms, case.Ks)


def filtered(case):
    """The case with both trailing-edge loops through the notch and the roll-off."""
    w1 = first_elastic_frequency(case)
    chain = [Block("notch", {"omega": w1, **NOTCH_DAMPING}), Block("lowpass2", dict(LOWPASS))]
    c = copy.copy(case)
    c.law = ControlLaw([Loop(1, 0, list(chain)), Loop(3, 0, list(chain))])
    return c


def run(case, G0, law: bool, label: str, maxiter: int = 30) -> dict:
    # fm_bound: the optimum of the held filters lies where the flutter crossing meets the roll instability, a kink
    # of FM = min(FM_f, FM_div) that held SLSQP at its iteration limit (KKT 4e-2); bounded by each, it converges.
    spec = frame.load("generate").te_loops_spec(case) | dict(ks_rho=frame.GM_KS_RHO, fm_bound=True)
    if law:
        spec |= dict(law=True, law_bounds=(0.5, 2.0))
    res = frame.verified_run(case, maxiter, start={"G": G0}, **spec)
    p = res.problem
    stopped = res.optimality is not None and not res.optimality.converged
    jump = (frame.jump_along_descent(p) or frame.gain_margin_switch(p)) if stopped else None
    m = design_model(p)
    dres = disk_analysis(m, case.q_design)
    ditems, dprob = check_disk(m, dres, tolerance_of(case)) if res.verified else ([], [])
    out = frame.values(p, ("G_closed", "q_f", "FM", "gm_pos_db", "J", "roll_moment"))
    out["optimality"] = res.optimality
    out |= {
        "L_req": p.model.ase.gains.options["L_req"],
        "q_max": p.model.ase.flutter.options["q_max"],
        "verified": res.verified and not dprob,
        "rounds": res.history_lines(),
        "record": design_record(
            p,
            "filter",
            label,
            res.verification,
            res.optimality,
            **({} if jump is None else {"not_converged_because": jump}),
        ),
        "jump": jump,
        "disk": dres,
        "disk_exact": ditems,
        "disk_problems": dprob,
        "model": m,
        "message": res.message,
    }
    p.cleanup()
    return out


def report(case, G0, results: dict, maxiter: int, maxiter_joint: int) -> list[str]:
    iter_text = f"{maxiter}, {maxiter_joint} in the joint run (12 variables)"
    acts = [a.surface for a in case.actuators]
    lines = [
        "# AFW-like wing: a notch and a roll-off in the roll-rate loops, designed with the gains",
        "",
        "Written by `python cases/afw_like/study_filter.py`. Not the AFW data. Both trailing-edge loops (TE_in and",
        "TE_out <- roll_rate, G1 = G3 = 0) through a notch at the first elastic mode "
        f"({first_elastic_frequency(case):.2f} rad/s,",
        f"zeta_zero {NOTCH_DAMPING['zeta_zero']}, zeta_pole {NOTCH_DAMPING['zeta_pole']}) and a second-order roll-off "
        f"({LOWPASS['omega']:g} rad/s, zeta {LOWPASS['zeta']}), `omase.control_law`.",
        "Every run: SLSQP on J = 0.1/FM + 1/GM_m (Eq. 42; FM from the lowest instability of any kind, GM_m the KS",
        "lower bound of the gain margins, rho = 10/dB), the roll requirement an equality constraint, from the",
        f"flutter-only path's first stable point (G2 = {G0[1, 0]:.4f}, G4 = {G0[3, 0]:.4f}), an optimise - verify - "
        "refit loop.",
        "FM in J is a variable bounded by the flutter and the zero-frequency margins (`fm_bound`: FM_b <= FM_f,",
        "FM_b <= FM_div): the same optimum as FM = min(FM_f, FM_div), without the kink where the two meet. SLSQP",
        f"iterations per round at most {iter_text}.",
        "State-space values with the exact ones of the tabulated doublet-lattice Q(ik) [in brackets]; disk margins",
        "alpha (skew 0) of each loop broken at its actuator command and of both loops at once (mu bound):",
        "",
        "| design | G2 | G4 | q_f [psi] | lowest instability [psi] | GM_2 [dB] | GM_4 [dB] | disk TE_in | "
        "disk TE_out | disk both | J | verified | cleared | converged |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, r in results.items():
        g, rec, dres = r["G_closed"], r["record"], r["disk"]
        ex = {x["loop"]: x["alpha_exact"] for x in r["disk_exact"]}
        by = {d.loop: d for d in dres.loops}
        disk = [frame.pair(by[i].alpha, ex.get(f"loop {acts[i]}"), ".3f") for i in (1, 3)]
        both = frame.pair(dres.multi.alpha, ex.get("all loops at once"), ".3f") if dres.multi is not None else "-"
        gm = {lp["actuator"]: (lp["gm_pos_db"], lp["gm_pos_db_exact"]) for lp in rec["margins"]}
        lines.append(
            f"| {label} | {g[1]:.4f} | {g[3]:.4f} | {frame.pair(rec['q_f'], rec['q_f_exact'])} | "
            f"{frame.instability_cell(rec)} | {frame.pair(*gm['TE_in'], '.2f')} | {frame.pair(*gm['TE_out'], '.2f')} | "
            f"{disk[0]} | {disk[1]} | {both} | "
            f"{r['J'][0]:.3f} | {'yes' if r['verified'] else 'NO'} | {frame.verdict_cell(rec)} | "
            f"{frame.optimality_cell(r['optimality'])} |"
        )
    f = results["gains and filters designed together"]
    law = f["model"].law
    lines += [
        "",
        "The filters of the joint design (start in brackets):",
        "",
        "| loop | parameter | value |",
        "|---|---|---|",
    ]
    start = filtered(case).law
    for _, li, key in law.parameters(acts, [s.name for s in case.sensors]):
        lines.append(
            f"| {acts[law.loops[li].actuator]} | {key} | {law.value(li, key):.4g} [{start.value(li, key):.4g}] |"
        )
    at_bound = [
        f"{acts[law.loops[li].actuator]} {key}"
        for _, li, key in law.parameters(acts, [s.name for s in case.sensors])
        if any(np.isclose(law.value(li, key), f * start.value(li, key), rtol=1e-6) for f in (0.5, 2.0))
    ]
    if at_bound:
        lines += ["", "At a bound (0.5x or 2x the start): " + ", ".join(at_bound) + "."]
    lines += [
        "",
        "What the filters cost the roll response: the roll requirement itself is steady (the filters have unit",
        f"gain at zero frequency, K(0) = G) and holds exactly in every design (L = {f['roll_moment'][0]:.2f} = L_req "
        f"{f['L_req']:.2f} lb in s/rad); the price is the filters' lag in the roll band "
        f"({ROLL_OMEGA:.3g} rad/s, 1 Hz):",
        "",
        "| design | filter gain at 1 Hz, TE_in / TE_out [dB] | filter phase at 1 Hz, TE_in / TE_out [deg] |",
        "|---|---|---|",
    ]
    for label, r in results.items():
        m = r["model"]
        if m.law is None:
            gain, ph = "0 / 0", "0 / 0"
        else:
            F = m.law.response(1j * ROLL_OMEGA, (len(acts), 1))
            gain = f"{20 * np.log10(abs(F[1, 0])):.2f} / {20 * np.log10(abs(F[3, 0])):.2f}"
            ph = f"{np.degrees(np.angle(F[1, 0])):.1f} / {np.degrees(np.angle(F[3, 0])):.1f}"
        lines.append(f"| {label} | {gain} | {ph} |")
    a, b, c = results.values()
    gm_min = {k: min(r["gm_pos_db"]) for k, r in results.items()}

    def flutter_text(r) -> str:
        q_max = r["q_max"]  # the case is in psi
        if r["record"]["q_f"] is None:
            return f"no flutter below q_max = {q_max:.3g} psi (FM held at its bound {r['FM'][0]:.2f})"
        return f"q_f {r['record']['q_f']:.3f} psi"

    lines += [
        "",
        "What the verified numbers say:",
        "",
        "- The standard filters alone (held at their start) move the design from "
        f"J {a['J'][0]:.3f} to {b['J'][0]:.3f}: {flutter_text(a)} -> {flutter_text(b)}, the smaller gain margin "
        f"{gm_min['static gains']:.2f} -> {gm_min['filters held at their start']:.2f} dB.",
        f"- Designing the filters with the gains gives J {c['J'][0]:.3f}: {flutter_text(c)}, the smaller gain "
        f"margin {gm_min['gains and filters designed together']:.2f} dB: "
        + (
            "the filter buys gain margin"
            if gm_min["gains and filters designed together"] > gm_min["static gains"]
            else "the filter does not buy gain margin here"
        )
        + " and "
        + (
            "flutter margin"
            if (c["record"]["q_f"] or np.inf) > (a["record"]["q_f"] or np.inf)
            else "costs flutter margin"
        )
        + " against the static-gain design, for the lag in the roll band above.",
        *[f"- Why {k} is not a first-order optimum: {r['jump']}." for k, r in results.items() if r.get("jump")],
        *[
            f"- {k} is not shown to be a first-order optimum: SLSQP stopped ({r['message']}) with the KKT residual "
            f"{r['optimality'].kkt:.0e} > 0.001, no jump of the lowest instability along the descent direction and "
            "no switch of a gain margin between two crossings."
            for k, r in results.items()
            if not r["optimality"].converged and not r.get("jump") and r["optimality"].kkt is not None
        ],
        "- The disk margins (gain and phase varying together) say the same loop by loop and with both loops",
        "  varying at once (the last disk column, never larger than either loop's).",
        "- Every instability counts: "
        + "; ".join(f"{k}: {frame.instability_text(r['record'])}" for k, r in results.items())
        + ". The notch and the roll-off have unit gain at zero frequency, so they leave the static roll-rate",
        "  feedback through the reversing trailing-edge surfaces as it is: "
        + (
            "every design here is cleared."
            if all(r["record"]["cleared"] for r in results.values())
            else "not cleared: "
            + "; ".join(f"{k} ({r['record']['reasons'][0]})" for k, r in results.items() if not r["record"]["cleared"])
            + ". A filter shapes the loops at the elastic modes; the roll instability needs another surface"
            " (`min_j.md`) or a stiffer wing (`structure.md`)."
        ),
        "",
        "Verification rounds:",
        "",
    ]
    lines += frame.rounds_lines(
        results.items(), lambda r: ["  - disk margins: " + "; ".join(r["disk_problems"])] if r["disk_problems"] else []
    )
    lines += ["", "![filter study](filter.png)", ""]
    return lines


def figure(case, results: dict, out: Path) -> None:
    w = np.geomspace(1.0, 1000.0, 600)
    fig, ax = frame.subplots(1, 2, figsize=(11, 4.2))
    for label, r in results.items():
        m = r["model"]
        if m.law is None:
            continue
        for i, ls in ((1, "-"), (3, "--")):
            F = np.array([m.law.response(1j * x, (4, 1))[i, 0] for x in w])
            ax[0].semilogx(w, 20 * np.log10(np.abs(F)), ls, label=f"{label}, {case.actuators[i].surface}")
            ax[1].semilogx(w, np.degrees(np.angle(F)), ls)
    for a, yl in zip(ax, ("filter gain [dB]", "filter phase [deg]")):
        a.set_xlabel("omega [rad/s]")
        a.set_ylabel(yl)
        a.grid(alpha=0.3, which="both")
    ax[0].legend(fontsize=7)
    frame.save_figure(fig, out / "filter.png", "AFW-like wing: the roll-rate loop filters, held and designed")


def main(argv=None) -> int:
    ap = frame.parser(path_memo=True)
    ap.add_argument(
        "--maxiter-joint",
        type=int,
        default=MAXITER_JOINT,
        help=f"SLSQP iteration limit per round of the joint gains-and-filters run (default {MAXITER_JOINT})",
    )
    args, case, out = frame.start(ap, argv)
    flutter_path = frame.load("study_flutter_path")
    path = flutter_path.shared_path(case, args.path_memo)["path"]
    G0 = path[frame.load("study_min_j").start_step(path)]["G"]
    results = {
        "static gains": run(case, G0, False, "static gains", args.maxiter),
        "filters held at their start": run(filtered(case), G0, False, "filters held at their start", args.maxiter),
        "gains and filters designed together": run(
            filtered(case), G0, True, "gains and filters designed together", args.maxiter_joint
        ),
    }
    figure(case, results, out)
    return frame.finish(
        out,
        "filter",
        [r["record"] for r in results.values()],
        report(case, G0, results, args.maxiter, args.maxiter_joint),
        slice(11, 16),
    )


if __name__ == "__main__":
    raise SystemExit(main())
