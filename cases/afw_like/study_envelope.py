"""Design for the whole envelope: the AFW-like roll law at Mach 0.7, 0.8 and 0.9 together (beyond the paper).

    python cases/afw_like/study_envelope.py [--maxiter N] [--out DIR]   # reports/afw_like/envelope.md, envelope.json

Three flight conditions, each a case with its Mach number's doublet-lattice tables and fit
(``afw_like_mach0.7.yaml``, ``afw_like_mach0.8.yaml``, ``afw_like.yaml``; ``python cases/afw_like/generate.py
--envelope``) at its own speed (V = M a, one speed of sound), all at q_d = 1.5 psi, flutter over q at that V (a
density sweep at that Mach, as in the wind tunnel). Design variables: the four roll-rate gains G1 .. G4 (the
minimum-J study's full law for SLSQP), shared by every condition; the single-point designs (each Mach number alone) from
the flutter-only path's first point stable at q_d, as the minimum-J study starts, and the design for the three from
the Mach 0.9 one. SLSQP minimises the worst condition's J (``J_worst``, a KS upper bound of the conditions' J,
:mod:`omase.om.multipoint`) subject to FM >= 0.44, GM >= 6 dB and |PM| >= 60 deg on both loops and a roll moment at
least the requirement (the Mach 0.9 start law's, -1120 lb in s/rad) at every condition; each run is an optimise -
verify - refit loop over every condition (:func:`omase.om.optimise_verified_conditions`). The same problem at
each Mach number alone gives its single-point design, then evaluated (and checked exactly) at the other two.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from openmdao.core.driver import Driver  # the run-once driver: the gains are evaluated, not moved

from omase.case import load_case
from omase.om import FlightCondition, optimise_verified_conditions
from omase.om.multipoint import conditions_record

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.append(str(Path(__file__).resolve().parent))  # study_frame.py, beside this script
import study_frame as frame  # noqa: E402

MACHS = (0.7, 0.8, 0.9)
FILES = {0.7: "afw_like_mach0.7.yaml", 0.8: "afw_like_mach0.8.yaml", 0.9: "afw_like.yaml"}
KS_RHO = 50.0  # the worst-case J: within ln(3)/50 = 0.022 of the largest J
TOGETHER = "Mach 0.7, 0.8, 0.9 together"


def conditions(machs=MACHS) -> list[FlightCondition]:
    return [FlightCondition(frame.HERE / FILES[m], name=f"mach{m:g}".replace(".", "_"), mach=m) for m in machs]


def spec(case, L_req: float) -> dict:
    """The minimum-J study's full law (every gain on the roll rate, the margins of the TE loops) with the roll
    requirement an inequality at every condition (one L_req for all)."""
    return frame.load("study_min_j").spec_for(case, ["LE_in", "LE_out", "TE_out"], True) | dict(L_req=L_req)


def roll_requirement(case) -> float:
    """L_req of every condition: the Mach 0.9 start law's roll moment (lb in s/rad), as the minimum-J study's."""
    from omase.om.group import prepare_condition

    return prepare_condition(frame.HERE / FILES[0.9], None, spec(case, None))[2].L_req


def start_gains(case, memo: Path | None = None) -> np.ndarray:
    """The flutter-only path's first point stable at q_d (the minimum-J study's start)."""
    path = frame.load("study_flutter_path").shared_path(case, memo)["path"]
    return np.array(path[frame.load("study_min_j").start_step(path)]["G"], float)


def design(maxiter: int, machs, L_req: float, log, G0: np.ndarray) -> dict:
    """One verified multi-condition run over ``machs`` from the gains ``G0``."""
    case = load_case(frame.HERE / FILES[0.9])
    res = optimise_verified_conditions(
        conditions(machs),
        lambda: frame.slsqp(maxiter),
        start={"G": G0},
        constraints=frame.REQUIREMENTS,
        aggregate="ks",
        worst_rho=KS_RHO,
        log=log,
        **spec(case, L_req),
    )
    p = res.problem
    G = np.array(p.get_val("G"), float)
    label = f"Mach {machs[0]:g} alone" if len(machs) == 1 else TOGETHER
    rec = conditions_record(p, "envelope", label, res.verifications, res.optimality)
    drv = p.driver
    out = dict(label=label, G=G, rounds=res.rounds, verified=res.verified, optimality=res.optimality, record=rec)
    out["counts"] = (int(drv._scipy_optimize_result.nit), drv.result.model_evals, drv.result.deriv_evals)
    out["jump"] = None
    if res.optimality is not None and not res.optimality.converged:  # why not: a root that J jumps at, if any
        for m in machs:
            out["jump"] = frame.jump_along_descent(p, prefix=f"conditions.{conditions((m,))[0].name}.")
            if out["jump"]:
                out["jump"] = f"at Mach {m:g}, {out['jump']}"
                break
    p.cleanup()
    return out


def evaluate_everywhere(G: np.ndarray, L_req: float, label: str, log) -> dict:
    """A design's gains at every condition of the envelope, each condition verified: a condition whose stored fit
    does not hold at these gains is refitted there (the loop of :func:`optimise_verified_conditions` with a driver
    that only evaluates, so the gains stay the design's)."""
    case = load_case(frame.HERE / FILES[0.9])
    res = optimise_verified_conditions(
        conditions(),
        Driver,
        start={"G": G},
        constraints=frame.REQUIREMENTS,
        worst_rho=KS_RHO,
        log=log,
        **spec(case, L_req),
    )
    p = res.problem
    assert np.array_equal(np.asarray(p.get_val("G")), G)  # evaluated, not moved
    rec = conditions_record(p, "envelope", label, res.verifications)
    p.cleanup()
    return rec


def _row(label: str, c: dict, L_req: float) -> str:
    r = c["record"]
    roll, L = c.get("roll_moment"), c.get("L_req", L_req)
    # The requirement is a rolling moment at least L_req (both negative here): short by the shortfall in %.
    short = None if roll is None else (1.0 - roll / L) * 100.0
    roll_cell = "-" if roll is None else f"{roll:.1f}" + (f" (short by {short:.1f} %)" if short > 0.05 else "")
    return (
        f"| {label} | {c['mach']:g} | {frame.instability_cell(r)} | {frame.pair(r['q_f'], r['q_f_exact'])} | "
        f"{frame.margin_cell(r, 'TE_in', 'gm_pos_db')} | {frame.margin_cell(r, 'TE_out', 'gm_pos_db')} | "
        f"{frame.margin_cell(r, 'TE_in', 'pm_pos_deg', '.1f')} | "
        f"{frame.margin_cell(r, 'TE_out', 'pm_neg_deg', '.1f')} | "
        f"{c.get('J', float('nan')):.3f} | {roll_cell} | {'yes' if c['verified'] else 'NO'} | "
        f"{frame.verdict_cell(r)} |"
    )


def main(argv=None) -> int:
    ap = frame.parser(maxiter=60, path_memo=True)
    args, case, out = frame.start(ap, argv)
    G0 = start_gains(case, args.path_memo)
    L_req = roll_requirement(case)
    lines_log: list[str] = []
    # Each Mach number alone, from the same start, then evaluated (and checked exactly) at the other two.
    singles = [
        design(args.maxiter, (m,), L_req, lambda x, m=m: lines_log.append(f"Mach {m:g} alone, {x}"), G0) for m in MACHS
    ]
    # The envelope starts where the single-Mach runs do, the flutter path's first point stable at q_d. (It had started
    # from the Mach 0.9 design, which is no first-order optimum: where that run stops moves with round-off, and with it
    # the envelope's path; a last-digit change of the sweep took the together run from converged, verified and cleared
    # at all three Mach numbers to unverified at Mach 0.7.)
    both = design(args.maxiter, MACHS, L_req, lambda m: lines_log.append(f"together, {m}"), G0)
    records = [
        evaluate_everywhere(
            s["G"], L_req, s["label"], lambda x, s=s: lines_log.append(f"{s['label']}: the design everywhere, {x}")
        )
        | {"optimality": s["record"].get("optimality")}
        for s in singles
    ] + [both["record"]]
    head = (
        "| design | Mach | lowest instability [psi] | q_f [psi] | GM_2 [dB] | GM_4 [dB] | PM+_2 [deg] | PM-_4 [deg] | "
        "J | roll moment [lb in s/rad] | verified | cleared |"
    )
    lines = [
        "# AFW-like wing: the roll law designed for three Mach numbers together (beyond the paper)",
        "",
        "Written by `python cases/afw_like/study_envelope.py`. "
        + __doc__.split("\n\n", 2)[2].replace("\n", " ").strip(),
        "",
        "Gains: "
        + "; ".join(
            f"{r['label']}: G = ({', '.join(f'{g:.4f}' for g in r['G'][:, 0])}) "
            f"(SLSQP {r['counts'][0]} it. / {r['counts'][1]} f / {r['counts'][2]} grad; "
            f"converged: {frame.optimality_cell(r['optimality'])})"
            for r in (*singles, both)
        ),
        "",
        "Every condition's values at each final design, state space with the exact frequency-domain ones of its own",
        "tabulated Q(ik) [in brackets]; cleared by the rule of `omase analyse` at that condition:",
        "",
        head,
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for rec in records:
        for c in rec["conditions"]:
            lines.append(_row(rec["design"], c, L_req))
    cleared = {rec["design"]: [c["mach"] for c in rec["conditions"] if c["cleared"]] for rec in records}
    roll_short = {
        rec["design"]: [c["mach"] for c in rec["conditions"] if c.get("roll_moment", L_req) > L_req * (1 - 5e-4)]
        for rec in records
    }

    def machs(ms):
        return ", ".join(f"{m:g}" for m in ms) or "none"

    lines += [
        "",
        "Cleared (FM, GM, PM by the rule of `omase analyse`): "
        + "; ".join(f"{d} at Mach {machs(ms)}" for d, ms in cleared.items())
        + f". Roll requirement (L <= L_req = {L_req:.1f} lb in s/rad) missed: "
        + "; ".join(f"{d} at Mach {machs(ms)}" for d, ms in roll_short.items())
        + ". J_worst (KS of the three J): "
        + ", ".join(f"{rec['design']} {rec['J_worst']:.3f}" for rec in records)
        + ".",
        *[
            x
            for r in (*singles, both)
            if r["jump"]
            for x in ("", f"Why {r['label']} is not a first-order optimum: {r['jump']}.")
        ],
        "",
        "Verification rounds (optimise - verify - refit over every condition):",
        "",
        *[f"- {x}" for x in lines_log],
        "",
    ]
    status = frame.finish(out, "envelope", records, lines, slice(0, None))
    # designs.json lists the single-condition studies of `omase design`; this study's designs, each with its
    # `conditions` list (docs/conventions.md), are committed beside its report.
    frame.write_designs(out, "envelope", records).replace(out / "envelope.json")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
