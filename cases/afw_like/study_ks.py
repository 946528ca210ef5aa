"""Flutter requirement as q_f (Eq. 10) or as a KS damping constraint, through the change of mechanism.

    python cases/afw_like/study_ks.py [--maxiter N]     # writes reports/afw_like/ks.md and ks.png

G1 = G3 = 0, G4 designed, G2 held to the roll requirement (equality constraint); SLSQP maximises the
smallest gain margin (J with the 1/FM term off: J = 1/GM_m) from the start law (G4 = 0, which flutters
below q_d) subject to the flutter requirement posed two ways:

- ``FM >= 0.44`` with FM from the lowest instability of any kind by root finding (Eq. 10, 18): exact, but it has
  a kink where the critical branch changes (the change of mechanism of the flutter-only path,
  study_flutter_path.py);
- ``ks_damping <= 0``: KS of the damping indicator of every root, oscillatory and real, at 24 dynamic pressures
  up to q_d (1 + 0.44): no root finding, smooth through the change.

A third run maximises the dynamic pressure of the roll instability q_div over the same variables (the roll
requirement held): the best a converged optimisation reaches with the trailing-edge gains alone. Both
optimisation paths, and the constraint functions scanned along G4, are written to the report.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from omase.analysis import model_of
from omase.om.verified import design_model, design_record
from omase.stability.damping import damping_ks, reference_frequency
from omase.stability.flutter import flutter
from omase.stability.frequency_domain import FDSystem, exact_flutter
from omase.static_aeroelastic import control_effectiveness

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.append(str(Path(__file__).resolve().parent))  # study_frame.py, beside this script
import study_frame as frame  # noqa: E402

FM_REQ = 0.44
KEYS = ("G_closed", "q_f", "q_div", "FM", "gm_pos_db", "J", "ks_damping")
PATH_KEYS = ("G_closed", "gm_pos_db")  # what the figure draws of each optimisation path
LABELS = {"FM": "FM >= 0.44 (root finding)", "ks": "KS damping <= 0", "q_div": "max q_div (roll instability)"}


def run(case, constraint: str, maxiter: int, recorder: Path) -> dict:
    """SLSQP with the flutter requirement as ``FM`` (lowest instability) or ``ks`` (KS damping), or (``q_div``)
    maximising the roll instability's dynamic pressure; verified and refitted as needed."""
    gen = frame.load("generate")
    cons = {"FM": {"FM": {"lower": FM_REQ}}, "ks": {"ks_damping": {"upper": 0.0}}, "q_div": {}}[constraint]
    objective = {"objective": "q_div", "objective_options": {"scaler": -1.0}} if constraint == "q_div" else {}
    t0 = time.perf_counter()
    res = frame.verified_run(
        case,
        maxiter,
        recorder=recorder,
        constraints=cons,
        ks_rho=frame.GM_KS_RHO,
        **objective,
        gains=[("TE_in", "roll_rate"), ("TE_out", "roll_rate")],
        dependent="TE_in",
        roll=gen.roll_spec(case),
        loops=[(1, 0), (3, 0)],
        roll_constraint=True,
        fm_weight=0.0,
        # The KS damping only where it is the constraint: the other runs report it at their final design (in every
        # evaluation it was a fifth of their cost and changed nothing of their path).
        **({"ks_damping": {"fm_req": FM_REQ}} if constraint == "ks" else {}),
    )
    p = res.problem
    seconds = time.perf_counter() - t0
    out = frame.values(p, [k for k in KEYS if k != "ks_damping"]) | frame.counts(res)
    out["ks_damping"] = frame.values(p, ["ks_damping"])["ks_damping"] if constraint == "ks" else final_ks(p)
    out |= dict(
        seconds=seconds,
        success=bool(res.driver.result.success),
        message=res.message,
        verified=res.verified,
        rounds=res.history_lines(),
        record=design_record(p, "ks", LABELS[constraint], res.verification, res.optimality),
        optimality=res.optimality,
    )
    p.cleanup()
    out["path"] = [c for cases in frame.recorded(recorder, len(res.rounds), PATH_KEYS) for c in cases]
    return out


def final_ks(p) -> np.ndarray:
    """The KS damping of a run's final design, as DampingKSComp computes it (the group's model, q_d, the grid)."""
    m = design_model(p)
    w_ref = reference_frequency(p.model.ase.options["model"].Ms, p.model.ase.options["model"].Ks)
    q_d = float(p.get_val("q_design")[0])
    return np.array([damping_ks(m.pencil(), q_d, m.G, fm_req=FM_REQ, derivatives=False, omega_ref=w_ref).value])


def scan(case, g4: np.ndarray) -> dict:
    """q_f and the KS damping along G4 with G2 from the roll requirement (baseline structure)."""
    gen = frame.load("generate")
    m = model_of(case)
    spec = gen.roll_spec(case)
    L = control_effectiveness(m.Ks, m.rfa.A0, case.q_design, np.array(spec["r"]), spec["rigid"]).elastic
    L = L[list(m.surface_of)]
    L_req = float(case.G[:, 0] @ L)
    qf, qx, qd, qdx, ks = [], [], [], [], []
    sysx = FDSystem.from_case(case)
    w_ref = reference_frequency(m.Ms, m.Ks)
    for g in g4:
        G = np.zeros_like(case.G)
        G[3, 0] = g
        G[1, 0] = (L_req - g * L[3]) / L[1]  # Eq. 40
        fr = flutter(m, case.q_max, G=G)
        ex = exact_flutter(sysx.with_gains(G), case.q_max)
        qf.append(fr.q_f or case.q_max)
        qx.append(ex.q_f or case.q_max)
        qd.append(fr.divergence_q or case.q_max)
        qdx.append(ex.divergence_q or case.q_max)
        ks.append(damping_ks(m.pencil(), case.q_design, G, fm_req=FM_REQ, derivatives=False, omega_ref=w_ref).value)
    return {
        "g4": g4,
        "q_f": np.array(qf),
        "q_f_exact": np.array(qx),
        "q_div": np.array(qd),
        "q_div_exact": np.array(qdx),
        "ks": np.array(ks),
    }


def main(argv=None) -> int:
    ap = frame.parser()
    ap.add_argument("--scan", type=int, default=41, help="points of the G4 scan")
    args, case, out = frame.start(ap, argv, histories=True)
    runs = {c: run(case, c, args.maxiter, out / "histories" / f"ks_{c}.sql") for c in ("FM", "ks", "q_div")}
    sc = scan(case, np.linspace(0.0, -0.045, args.scan))
    q_top = case.q_design * (1 + FM_REQ)

    fig, ax = frame.subplots(1, 3, figsize=(15, 4.2))
    a = ax[0]
    a.plot(sc["g4"], sc["q_f"], "k-", label="q_f, flutter (state space)")
    a.plot(sc["g4"], sc["q_f_exact"], "k:", lw=2, label="q_f (exact, tabulated Q)")
    a.plot(sc["g4"], sc["q_div"], "C2-", label="q_div, roll instability (state space)")
    a.plot(sc["g4"], sc["q_div_exact"], "C2:", lw=2, label="q_div (exact)")
    a.axhline(q_top, color="0.5", ls="--", label="q_d (1 + 0.44)")
    a.set_xlabel("G4 [rad/(rad/s)]")
    a.set_ylabel("q [psi]")
    b = a.twinx()
    b.plot(sc["g4"], sc["ks"], "C1-", label="KS damping")
    b.axhline(0.0, color="C1", ls=":")
    b.set_ylabel("KS damping (every root)", color="C1")
    a.set_title("constraints along G4 (G2 from the roll requirement)", wrap=True)
    a.legend(loc="lower left", fontsize=8)
    for (c, r), col in zip(runs.items(), ("C0", "C3", "C2")):
        g4 = [e["G_closed"][3] for e in r["path"]]
        lab = LABELS[c]
        ax[1].plot(g4, "o-", color=col, ms=3, label=lab)
        ax[2].plot([e["gm_pos_db"].min() for e in r["path"]], "o-", color=col, ms=3, label=lab)
    ax[1].set_xlabel("SLSQP evaluation")
    ax[1].set_ylabel("G4")
    ax[1].legend(fontsize=8)
    ax[2].set_xlabel("SLSQP evaluation")
    ax[2].set_ylabel("GM_m [dB]")
    for x in ax:
        x.grid(alpha=0.3)
    frame.save_figure(
        fig, out / "ks.png", "AFW-like wing: maximise GM_m subject to the flutter requirement, FM vs KS damping"
    )

    i_kink = int(np.argmax(sc["q_f"]))
    qr = frame.load("study_min_j").reversal_pressures(case)
    lines = [
        "# AFW-like wing: the flutter requirement as FM (root finding) or as a KS damping constraint",
        "",
        "Written by `python cases/afw_like/study_ks.py`. G1 = G3 = 0; SLSQP maximises GM_m (J = 1/GM_m, GM_m the KS",
        "lower bound of the two gain margins, rho = 10/dB) over G4 with G2 held to the roll requirement, from the",
        f"start law (G4 = 0, which flutters below q_d), subject to the flutter requirement as FM >= {FM_REQ} (FM from",
        "the lowest instability of any kind, flutter or zero-frequency, by root finding) or as KS damping <= 0 (KS,",
        "rho = 1000, of the damping indicator of every root, oscillatory and real, at 24 points up to q_d (1 + "
        f"{FM_REQ}) = {q_top:.2f} psi).",
        "A third run maximises q_div, the dynamic pressure of the roll instability, over the same variables. Each run",
        "is an optimise - verify - refit loop. The KS damping is a state-space quantity (damping off the imaginary",
        "axis is not tabulated, so it has no exact counterpart); the instabilities and margins of the final designs",
        "are verified [state-space values in brackets beside the exact ones for the lowest instability]:",
        "",
        "| run | G2 | G4 | q_f [psi] | lowest instability [psi] | KS damping | GM_2 [dB] | GM_4 [dB] | verified | "
        "cleared | converged | SLSQP it. / f / grad | exit |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    for c, r in runs.items():
        g, rec = r["G_closed"], r["record"]
        gm = [frame.margin_cell(rec, a, "gm_pos_db") for a in ("TE_in", "TE_out")]
        lines.append(
            f"| {LABELS[c]} | {g[1]:.4f} | {g[3]:.4f} | {frame.pair(rec['q_f'], rec['q_f_exact'])} | "
            f"{frame.instability_cell(rec)} | {r['ks_damping'][0]:.4f} | {gm[0]} | {gm[1]} | "
            f"{'yes' if r['verified'] else 'NO'} | {frame.verdict_cell(rec)} | "
            f"{frame.optimality_cell(r['optimality'])} | {r['iterations']} / {r['n_eval']} / {r['n_grad']} | "
            f"{r['message']} |"
        )
    lines += ["", "Verification rounds:", ""]
    lines += frame.rounds_lines((LABELS[c], r) for c, r in runs.items())
    cleared = [c for c, r in runs.items() if r["record"]["cleared"]]
    qd_best = runs["q_div"]["record"]["divergence_q_exact"]
    conv = runs["q_div"]["optimality"] is not None and runs["q_div"]["optimality"].converged
    lines += [
        "",
        "What it shows:",
        "",
        f"- The trailing-edge surfaces reverse at {qr['TE_in']:.3f} psi (TE_in) and {qr['TE_out']:.3f} psi (TE_out),",
        f"  below q_d (1 + {FM_REQ}) = {q_top:.2f} psi. Past reversal the roll-rate feedback through them drives the",
        "  roll-subsidence root through zero frequency (the green curves of the left plot, q_div along G4, state space",
        "  and exact): the instability Eq. 10 counts and the paper's q_f (the oscillatory crossing) does not.",
        "- The best the trailing-edge gains can do for it: maximising q_div with the roll requirement held reaches "
        + ("none below q_max" if qd_best is None else f"{qd_best:.3f} psi (exact)")
        + (" at a converged optimum." if conv else " (NOT a converged optimum: see the table).")
        + (
            f" That is below {q_top:.2f} psi, so no G1 = G3 = 0 law meets FM >= {FM_REQ}: "
            if qd_best is not None and qd_best < q_top
            else f" That is not below {q_top:.2f} psi: the roll instability alone does not rule these gains out. "
        ),
        "  "
        + (
            f"cleared here: {', '.join(LABELS[c] for c in cleared)}."
            if cleared
            else "no design of this study is cleared (reasons in the table)."
        ),
        "  What it takes: the leading-edge surfaces, which do not reverse below q_max (the free-gain minimum-J",
        "  designs, `min_j.md`), or a stiffer wing that moves the reversals up (`structure.md`).",
        f"- Along G4 (left), q_f peaks at {sc['q_f'][i_kink]:.3f} psi (exact {sc['q_f_exact'][i_kink]:.3f}) near G4 = "
        f"{sc['g4'][i_kink]:.4f}: the change of",
        "  flutter mechanism, where q_f has a kink and dq_f/dG4 changes sign abruptly. The KS damping has no kink",
        "  there; it counts the real roll root as well, so it is positive wherever that root is unstable below",
        f"  {q_top:.2f} psi, and the 1 % structural damping keeps it near -0.01 at low q (KS <= 0 asks for a little",
        "  more than FM >= 0.44). KS costs one eigen-solution per grid point and no root finding.",
        "",
        "![q_f, q_div and KS along G4, and the optimisation paths](ks.png)",
        "",
    ]
    return frame.finish(out, "ks", [r["record"] for r in runs.values()], lines, slice(7, 11))


if __name__ == "__main__":
    raise SystemExit(main())
