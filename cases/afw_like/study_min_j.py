"""Minimise J = 0.1/FM + 1/GM_m on the AFW-like wing (the paper's Figs. 8-9 and Table 3), both drivers.

    python cases/afw_like/study_min_j.py [--maxiter N]     # writes reports/afw_like/min_j.md and PNGs

Start: the first point of the flutter-only path that is stable at q_d (Eq. 42 needs it; the paper took the
end of its second step). Steepest descent with the paper's rule (initial step 0.01, halved whenever J rises),
G2 dependent on the roll requirement (Eq. 40-41): (a) G1 = G3 = 0, G4 designed; (b) G1, G3, G4 designed.
The same two problems with SLSQP and the roll requirement as an equality constraint. With the leading-edge gains
free, both drivers hold the clearance requirements (FM >= 0.44, |GM| >= 6 dB, |PM| >= 60 deg): SLSQP as
constraints, the steepest descent by its constrained step (``omase.descent``: the paper's step projected onto the
linearised requirements, accepted when the exact penalty merit falls); each is moved inward by its exact shortfall
where the state space meets it and the exact solution does not. FM is that
of the lowest instability of any kind (Eq. 10), GM_m the KS lower bound of the gain margins (rho = 10/dB, so that J is
differentiable at its minimum; the paper's min has a kink there).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from omase.analysis import model_of
from omase.om import SteepestDescentDriver
from omase.om.verified import design_record
from omase.static_aeroelastic import reversal_q

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.append(str(Path(__file__).resolve().parent))  # study_frame.py, beside this script
import study_frame as frame  # noqa: E402

GAIN_BOUND = 0.16  # |G| <= 0.16 (DesignSpec's default): the design variables are scaled by it
SD_STEP = 0.01 / GAIN_BOUND  # the paper's initial step, 0.01 rad/(rad/s), in the driver's scaled units
PAPER_TABLE3 = {
    "flutter only": [0, -0.150, 0, 0.070, 2.005, 0.336, 3.54, 1.27, 1.090],
    "min J, G1 = G3 = 0": [0, -0.145, 0, 0.057, 1.896, 0.264, 2.89, 2.90, 0.727],
    "min J": [-0.049, -0.143, 0.045, 0.054, 1.930, 0.286, 3.26, 3.26, 0.656],
}


def spec_for(case, free: list[str], constraint: bool) -> dict:
    gen = frame.load("generate")
    gains = [(s, "roll_rate") for s in ["TE_in"] + free]
    return dict(
        gains=gains,
        dependent="TE_in",
        roll=gen.roll_spec(case),
        loops=[(1, 0), (3, 0)],
        roll_constraint=constraint,
        ks_rho=frame.GM_KS_RHO,  # a smooth J: its minimum has a gradient a first-order check can show
    )


KEYS = ("G_closed", "q_f", "omega_f", "q_div", "FM", "gm_pos_db", "pm_pos_deg", "pm_neg_deg", "J", "roll_moment")


def _joined_history(drivers, cases_by_round) -> tuple[list, list]:
    """The steepest-descent history across verification rounds (each round starts where the previous one ended)
    and the recorded evaluations aligned with it (each round records its start, its trials and a final
    re-evaluation at the point it keeps)."""
    hist, cases = [], []
    for d, cs in zip(drivers, cases_by_round):
        first = 0 if not hist else 1
        base = hist[-1][0] if hist else 0
        hist += [(base + e[0], *e[1:]) for e in d.history[first:]]
        cases += cs[first : len(d.history)]
    return hist, cases


def start_step(path: list[dict]) -> int:
    """The first point of the flutter-only path that is stable at q_d (Eq. 42 needs it)."""
    return next(i for i, p in enumerate(path) if p["stable_at_qd"] and p["q_f"] is not None)


def run(
    case,
    G0: np.ndarray,
    free: list[str],
    make_driver,
    constraint: bool = False,
    recorder: Path | None = None,
    label: str = "",
    requirements: dict | None = None,
) -> dict:
    """One verified design run (optimise - check - refit, :func:`omase.om.optimise_verified`); with ``recorder``
    every driver evaluation of every round is kept there (and returned as ``cases``); ``requirements``: the
    clearance requirements as constraints (both drivers)."""
    t0 = time.perf_counter()
    log: list[str] = []
    res = frame.verified_run(
        case,
        make_driver,
        start={"G": G0},
        recorder=recorder,
        log=log.append,
        constraints=requirements,
        **spec_for(case, free, constraint),
    )
    p = res.problem
    jump = None if res.optimality is None or res.optimality.converged else frame.jump_along_descent(p)
    out = frame.values(p, KEYS)
    out["seconds"] = time.perf_counter() - t0
    out["L_req"] = p.model.ase.gains.options["L_req"]
    out["n_eval"] = sum(d.result.model_evals for d in res.drivers)
    out["n_grad"] = sum(d.result.deriv_evals for d in res.drivers)
    out["verified"], out["rounds"], out["verification"] = res.verified, res.history_lines(), res.verification
    extra = {} if jump is None else {"not_converged_because": jump}
    out["record"] = design_record(p, "min_j", label, res.verification, res.optimality, **extra)
    out["jump"] = jump
    out["optimality"] = res.optimality
    out["drivers"] = res.drivers
    out["message"] = res.message
    p.cleanup()
    if recorder is not None:
        out["cases_by_round"] = frame.recorded(recorder, len(res.rounds), KEYS)
    return out


def figures(h: list, cases: list[dict], out: Path) -> None:
    """Fig. 8 (J, q_f, GM_2 and GM_4 per steepest-descent evaluation) and Fig. 9 (J versus G4 with the
    expected-next-J segment of every step, drawn from the gradient at the point it left)."""
    its = [e[0] for e in h]
    acc = np.array([e[4] for e in h])
    fig, ax = frame.subplots(2, 2, figsize=(11, 7), sharex=True)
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
    title = "Fig. 8 (this wing): G1 = G3 = 0, steepest descent on J, step 0.01 halved on a rise"
    frame.save_figure(fig, out / "min-j-steps.png", title)

    fig, axes = frame.subplots(1, 2, figsize=(12, 4.5))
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
            a.set_title("zoom on the steps near the minimum", wrap=True)
        else:
            a.set_ylim(0.0, 1.15 * J.max())
            a.set_title("all steps (expected segments clipped at J = 0)", wrap=True)
            a.legend()
    frame.save_figure(fig, out / "min-j-g4.png", "Fig. 9 (this wing): J versus G4 with the expected-next-J segments")


def main(argv=None) -> int:
    ap = frame.parser(maxiter=None, path_memo=True)
    ap.add_argument("--maxiter", type=int, default=200, help="steepest-descent iteration limit (default 200)")
    ap.add_argument("--slsqp-maxiter", type=int, default=30, help="SLSQP iteration limit (default 30)")
    args, case, out = frame.start(ap, argv, histories=True)
    flutter_path = frame.load("study_flutter_path")
    fp = flutter_path.shared_path(case, args.path_memo)  # the whole flutter-only path: start and best point
    path = fp["path"]
    start = start_step(path)
    G0 = path[start]["G"]
    results, histories = {}, {}
    rec = out / "histories"
    for label, free, tag in (("min J, G1 = G3 = 0", ["TE_out"], "g4"), ("min J", ["LE_in", "LE_out", "TE_out"], "all")):

        def sd():
            return SteepestDescentDriver(maxiter=args.maxiter, step=SD_STEP, disp=False)

        def slsqp():
            return frame.slsqp(args.slsqp_maxiter)

        # With the leading-edge gains free, both drivers minimise J subject to the clearance requirements: without
        # them the steepest descent ends at PM-_4 = -24 deg (the paper's J has no phase-margin term) and SLSQP where a
        # lightly damped low-frequency root meets the axis, which no fit follows (3 rounds, 90 iterations,
        # unverified). With G1 = G3 = 0 they cannot be met (the roll instability below 2.16 psi), and the runs show
        # the plain minimum the paper's comparison needs.
        req = frame.REQUIREMENTS if tag == "all" else None
        name = f"{label} (steepest descent)"
        results[name] = r = run(case, G0, free, sd, recorder=rec / f"min_j_{tag}_sd.sql", label=name, requirements=req)
        hist, cases = _joined_history(r["drivers"], r["cases_by_round"])
        r["iterations"] = len([e for e in hist if e[4]]) - 1
        histories[label] = (hist, cases)
        name = f"{label} (SLSQP)"
        results[name] = r = run(
            case,
            G0,
            free,
            slsqp,
            constraint=True,
            recorder=rec / f"min_j_{tag}_slsqp.sql",
            label=name,
            requirements=req,
        )
        r["iterations"] = sum(int(d._scipy_optimize_result.nit) for d in r["drivers"])

    figures(*histories["min J, G1 = G3 = 0"], out)
    records = [r["record"] for r in results.values()]
    return frame.finish(out, "min_j", records, report(case, fp, start, G0, results), slice(5, None))


def reversal_pressures(case) -> dict[str, float | None]:
    """The control-reversal dynamic pressure of every surface of the baseline wing (psi; None: none below q_max)."""
    m, spec = model_of(case), frame.load("generate").roll_spec(case)
    q = reversal_q(m.Ks, m.rfa.A0, np.asarray(spec["r"], float), spec["rigid"], float(case.q_max))
    return {a.surface: q[m.surface_of[i]] for i, a in enumerate(m.actuators)}


def _m(rec: dict, loop: int, name: str) -> tuple:
    """(state space, exact) of one margin of loop ``loop`` (actuator index) in a design record."""
    for lp in rec["margins"]:
        if lp["actuator"] == ("LE_in", "TE_in", "LE_out", "TE_out")[loop]:
            return lp[name], lp[f"{name}_exact"]
    return None, None


def _fm(rec: dict, case) -> str:
    """FM from the lowest instability of any kind (exact), the state space in brackets."""
    li = rec["lowest_instability"]

    def f(q):
        return f"> {case.q_max / case.q_design - 1:.2f}" if q is None else f"{q / case.q_design - 1:.3f}"

    return f"{f(li['q_exact'])} [{f(li['q'])}]"


def report(case, fp: dict, start: int, G0: np.ndarray, results: dict) -> list[str]:
    """min_j.md from the verified results: state space beside the exact values, the paper's Table 3 apart."""
    path = fp["path"]
    best = path[fp["best"]]
    brec = frame.record("flutter_path", "best point", *best["analysis"])
    lines = [
        "# AFW-like wing: minimise J (the paper's Figs. 8-9 and Table 3), both drivers, every final design checked",
        "",
        "Written by `python cases/afw_like/study_min_j.py`. Not the AFW data. Start: step "
        f"{start} of the flutter-only path (G2 = {G0[1, 0]:.4f}, G4 = {G0[3, 0]:.4f}), its first point stable at",
        f"q_d = {case.q_design} psi. Every run is an optimise - verify - refit loop (`omase.om.optimise_verified`):",
        "the steepest descent checks every accepted design against the exact frequency-domain solution of the",
        "tabulated doublet-lattice Q(ik), SLSQP its final design; where a check fails the fit is refitted at that",
        "design and the run continues from it. SLSQP holds the roll requirement as an equality. With the",
        "leading-edge gains free, both drivers hold the clearance requirements (FM >= 0.44, |GM| >= 6 dB, |PM| >= 60",
        "deg): SLSQP as constraints, the steepest descent by its constrained step (the paper's step projected onto",
        "the linearised requirements, `omase.descent`), each moved inward by the exact shortfall where the state",
        "space meets it and the exact solution does not. J = 0.1/FM + 1/GM_m (Eq. 42) with FM from the lowest",
        "instability of any kind (Eq. 10: flutter or a zero-frequency root) and GM_m the KS lower bound of GM_2 and",
        "GM_4 (rho = 10/dB, at most 0.07 dB below the smaller: J is then differentiable at its minimum, where the",
        "paper's min has a kink). Cleared: the rule of `omase analyse` (every instability, every margin, exact",
        "values); converged: the KKT residual of `omase.optimality`. State-space values with the exact ones [in",
        "brackets] (lowest instability and FM: exact first, state space in brackets):",
        "",
        "| design | G1 | G2 | G3 | G4 | q_f [psi] | omega_f [rad/s] | lowest instability [psi] | FM | GM_2 [dB] | "
        "GM_4 [dB] | PM+_2 [deg] | PM-_4 [deg] | J | verified | cleared | converged |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        f"| flutter only, best point | 0 | {best['G'][1, 0]:.4f} | 0 | {best['G'][3, 0]:.4f} | "
        f"{frame.pair(best['q_f'], best['q_f_exact'], '.3f')} | "
        f"{frame.pair(best['omega_f'], best['omega_f_exact'], '.1f')} | "
        f"{frame.instability_cell(brec)} | {_fm(brec, case)} | {best['gm_pos_2']:.2f} | {best['gm_pos_4']:.2f} | "
        f"- | - | - | {'yes' if best['verified'] else 'NO'} | {'yes' if brec['cleared'] else 'NO'} | - |",
    ]
    for label, r in results.items():
        g, rec = r["G_closed"], r["record"]
        lines.append(
            f"| {label} | {g[0]:.4f} | {g[1]:.4f} | {g[2]:.4f} | {g[3]:.4f} | "
            f"{frame.pair(rec['q_f'], rec['q_f_exact'], '.3f')} | "
            f"{frame.pair(rec['omega_f'], rec['omega_f_exact'], '.1f')} | "
            f"{frame.instability_cell(rec)} | {_fm(rec, case)} | {frame.pair(*_m(rec, 1, 'gm_pos_db'), '.2f')} | "
            f"{frame.pair(*_m(rec, 3, 'gm_pos_db'), '.2f')} | "
            f"{frame.pair(*_m(rec, 1, 'pm_pos_deg'), '.1f')} | {frame.pair(*_m(rec, 3, 'pm_neg_deg'), '.1f')} | "
            f"{r['J'][0]:.3f} | {'yes' if r['verified'] else 'NO'} | {'yes' if rec['cleared'] else 'NO'} | "
            f"{frame.optimality_cell(r['optimality'])} |"
        )
    lines += [
        "",
        "The paper's Table 3 (the AFW, for the trends only):",
        "",
        "| design | G1 | G2 | G3 | G4 | q_f [psi] | FM | GM_2 [dB] | GM_4 [dB] | J |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {key} | {pp[0]} | {pp[1]} | {pp[2]} | {pp[3]} | {pp[4]} | {pp[5]} | {pp[6]} | {pp[7]} | {pp[8]} |"
        for key, pp in PAPER_TABLE3.items()
    ]
    lines += [
        "",
        "Verification rounds of each run (fit, why the driver stopped, the check of its last design, refits):",
        "",
    ]
    lines += frame.rounds_lines(
        results.items(),
        lambda r: [] if r["verified"] else [f"  - **{r['message']}**: " + "; ".join(r["record"]["problems"][:3])],
    )
    L_req = results["min J (SLSQP)"]["L_req"]
    lines += [
        "",
        "Cost of each run, all rounds (analytic gradients throughout; histories in `reports/afw_like/histories/*.sql`,",
        "OpenMDAO recorders, one file per round):",
        "",
        "| design | driver | rounds | iterations | function evaluations | gradient evaluations | final J | exit |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, r in results.items():
        key, drv = label.split(" (")
        lines.append(
            f"| {key} | {drv[:-1]} | {len(r['rounds'])} | {r['iterations']} | {r['n_eval']} | {r['n_grad']} | "
            f"{r['J'][0]:.4f} | {r['message']} |"
        )
    sd4, sdall = results["min J, G1 = G3 = 0 (steepest descent)"], results["min J (steepest descent)"]
    sl4, slall = results["min J, G1 = G3 = 0 (SLSQP)"], results["min J (SLSQP)"]
    gm2, gm4 = sd4["gm_pos_db"]
    j_all, j_4 = min(sdall["J"][0], slall["J"][0]), min(sd4["J"][0], sl4["J"][0])
    verified = [k for k, r in results.items() if r["verified"]]
    cleared = [k for k, r in results.items() if r["record"]["cleared"]]
    converged = [k for k, r in results.items() if r["optimality"] is not None and r["optimality"].converged]
    qr = reversal_pressures(case)
    te4 = [sd4["record"], sl4["record"]]
    lines += [
        "",
        f"Every design meets the roll requirement L_req = {L_req:.2f} lb in s/rad (the dependent G2 for steepest",
        "descent, an equality constraint for SLSQP). What the verified numbers say, beside the paper:",
        "",
        "- Eq. 10 counts every root, and so do FM and the clearance here (the paper's own q_f is the lowest",
        "  oscillatory crossing). With G1 = G3 = 0 the roll law acts through the trailing-edge surfaces alone, which",
        f"  reverse at {qr['TE_in']:.3f} psi (TE_in) and {qr['TE_out']:.3f} psi (TE_out), below q_d (1 + 0.44) = "
        f"{1.44 * case.q_design:.2f} psi.",
        "  Past reversal the roll-rate feedback drives the roll-subsidence root to the right: "
        + "; ".join(f"{r['design']}: {frame.instability_text(r)}" for r in te4)
        + ". Minimising J trades that FM against the gain margins; no G1 = G3 = 0 design can hold the roll",
        "  requirement without the roll instability below 2.16 psi (the study of the KS constraint, `ks.md`, shows the",
        "  best FM a converged run reaches), so these designs are not cleared.",
        f"- Minimising J {'lowers' if sd4['q_f'][0] < best['q_f'] else 'raises'} q_f from the flutter-only best point "
        f"({best['q_f']:.3f} psi) to {sd4['q_f'][0]:.3f} psi (steepest descent, G1 = G3 = 0) while GM_2 rises from "
        f"{best['gm_pos_2']:.2f} to {gm2:.2f} dB: the trade the paper shows (2.005 -> 1.896 psi, 3.54 -> 2.89 dB).",
        f"- At the steepest-descent minimum GM_2 and GM_4 are {gm2:.2f} and {gm4:.2f} dB: "
        + (
            "equal to 0.1 dB, as in the paper (2.89 / 2.90)."
            if abs(gm2 - gm4) < 0.1
            else "not equal (the paper: 2.89 / 2.90 dB); here another margin or the flutter term is active."
        ),
        f"- Freeing the leading-edge gains {'lowers' if j_all < j_4 else 'does not lower'} J "
        f"(best {j_all:.3f} against {j_4:.3f}); the paper: 0.656 against 0.727. The leading-edge surfaces do not",
        "  reverse below q_max (their effectiveness grows with q), so the free-gain designs take the roll moment",
        "  without the roll instability: "
        + "; ".join(f"{r['record']['design']}: {frame.instability_text(r['record'])}" for r in (sdall, slall))
        + ".",
        f"- Cleared by the rule of `omase analyse` (every instability, every margin, exact values): {len(cleared)} of "
        f"{len(results)}"
        + (f" ({', '.join(cleared)})" if cleared else "")
        + ". Not cleared: "
        + (
            "none"
            if len(cleared) == len(results)
            else "; ".join(
                f"{k}: {r['record']['reasons'][0]}" for k, r in results.items() if not r["record"]["cleared"]
            )
        )
        + ".",
        "- First-order optimality (KKT residual in the driver's scaled variables, `omase.optimality`): "
        f"{len(converged)} "
        f"of {len(results)} final designs converged"
        + (
            ""
            if len(converged) == len(results)
            else "; not converged: "
            + "; ".join(
                f"{k} ({r['optimality'].message if r['optimality'] is not None else 'not checked'})"
                for k, r in results.items()
                if k not in converged
            )
        )
        + ".",
        *[f"- Why {k} is not a first-order optimum: {r['jump']}." for k, r in results.items() if r.get("jump")],
        f"- Verified final designs: {len(verified)} of {len(results)}"
        + ("" if len(verified) == len(results) else " (the others are listed with the disagreement that remained)")
        + ". The previous version of this study, on a 4-lag fit that nothing checked, reported 5.41 and",
        "  5.86 psi for the two free-gain minimum-J designs; on the tabulated aerodynamics those designs flutter at",
        "  2.65 psi on another mode.",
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
    return lines


if __name__ == "__main__":
    raise SystemExit(main())
