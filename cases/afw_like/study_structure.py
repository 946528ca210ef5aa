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

import sys
import time
from pathlib import Path

import numpy as np

from omase.fits import fit_case
from omase.om.verified import design_record
from omase.stability.flutter import flutter
from omase.stability.margins import margins
from omase.statespace import ASEModel
from omase.structure.beam import modal_analysis
from omase.verification import tolerance_of, verify

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.append(str(Path(__file__).resolve().parent))  # study_frame.py, beside this script
import study_frame as frame  # noqa: E402

OUT_KEYS = ("G_closed", "q_f", "omega_f", "FM", "gm_pos_db", "gm_neg_db", "pm_pos_deg", "pm_neg_deg", "J")


def _label(weight: float | None) -> str:
    return "control only" if weight is None else f"structure + control, w = {weight:g}"


def start_gains(case, memo: Path | None = None) -> np.ndarray:
    """The start: the flutter-only path's first point stable at q_d (as study_min_j.py starts); ``memo``: the
    path shared within one ``omase design`` run."""
    fp = frame.load("study_flutter_path").shared_path(case, memo)
    return next(p["G"] for p in fp["path"] if p["stable_at_qd"] and p["q_f"] is not None)


def design(
    case, weight: float | None, maxiter: int, recorder: Path | None = None, G0: np.ndarray | None = None
) -> dict:
    """One SLSQP run: ``weight`` None = control only (structure fixed), else the mass-penalty weight w."""
    gen = frame.load("generate")
    basis, p0, lo, hi = gen.structural_basis()
    spec = gen.te_loops_spec(case) | dict(ks_rho=frame.GM_KS_RHO)
    if weight is not None:
        spec |= dict(basis=basis, struct_bounds=(lo, hi), mass_penalty=float(weight))
    G = (start_gains(case) if G0 is None else G0).copy()
    start = {"G": G} | ({"p_struct": p0} if weight is not None else {})
    t0 = time.perf_counter()
    res = frame.verified_run(
        case,
        maxiter,
        start=start,
        recorder=recorder,
        objective="J" if weight is None else "J_mass",
        constraints=frame.REQUIREMENTS,
        **spec,
    )
    p = res.problem
    out = frame.values(p, OUT_KEYS) | frame.counts(res)
    out["p"] = np.array(p.get_val("p_struct")).ravel().copy() if weight is not None else p0.copy()
    out["mass"] = basis.mass(out["p"])
    out["mass0"] = basis.mass(p0)
    out["Ms"], out["Ks"] = (np.array(p.get_val(k)).copy() for k in ("Ms", "Ks"))
    label = _label(weight)
    out |= dict(
        weight=weight,
        seconds=time.perf_counter() - t0,
        success=bool(res.driver.result.success),
        names=basis.names,
        L_req=float(p.model.ase.gains.options["L_req"]),
        roll=float(p.get_val("roll_moment")[0]),
        verified=res.verified,
        rounds=res.history_lines(),
        record=design_record(
            p,
            "structure",
            label,
            res.verification,
            res.optimality,
            added_mass=float(basis.mass(out["p"]) / basis.mass(p0) - 1),
        ),
        optimality=res.optimality,
        rfa=res.rfa,
    )
    out["cleared"] = out["record"]["cleared"]
    p.cleanup()
    return out


def fresh_check(case, r: dict) -> dict:
    """Flutter and margins of the final design from a fresh modal analysis of the modified FE model (new
    modes, doublet-lattice GAFs and minimum-state fit) beside the fixed-modal-basis prediction."""
    gen = frame.load("generate")
    bm = gen.fe_beam(r["p"])
    fresh = gen.afw_like(bm=bm)
    fresh.G = r["G_closed"].reshape(case.G.shape)
    fresh.q_design, fresh.q_max = case.q_design, case.q_max
    m_new = ASEModel.from_case(fresh, fit_case(fresh))  # the automatic fit, verified at the fresh design's gains
    m_old = ASEModel.from_case(case, r["rfa"]).with_(Ms=r["Ms"], Ks=r["Ks"], G=fresh.G)
    res = {}
    for label, m in (("fixed basis", m_old), ("fresh modes", m_new)):
        f = flutter(m, case.q_max)
        mg = margins(m, case.q_design, loops=[(1, 0), (3, 0)])
        v = verify(m, f, mg, tolerance_of(case), q_unit="psi")
        ex = {(x["actuator"]): x for x in v.loops}
        lp = {x.i: x for x in mg.loops}
        w2 = np.linalg.eigvals(np.linalg.solve(m.Ms, m.Ks)).real
        rec = frame.record("structure", label, m, f, mg, v)
        res[label] = {
            "record": rec,
            "q_f": f.q_f,
            "omega_f": f.omega_f,
            "q_f_exact": v.q_f_exact,
            "omega_f_exact": v.omega_f_exact,
            "verified": v.ok,
            "freq_hz": np.sqrt(np.sort(np.abs(w2)))[1:] / (2 * np.pi),
            "gm2": lp[1].gm_pos.value,
            "gm4": lp[3].gm_pos.value,
            "pm2": lp[1].pm_pos.value,
            "pm4": lp[3].pm_neg.value,
            "gm2_exact": ex.get("TE_in", {}).get("gm_pos_db_exact"),
            "gm4_exact": ex.get("TE_out", {}).get("gm_pos_db_exact"),
            "pm2_exact": ex.get("TE_in", {}).get("pm_pos_deg_exact"),
            "pm4_exact": ex.get("TE_out", {}).get("pm_neg_deg_exact"),
        }
    res["fe_hz"] = modal_analysis(bm, gen.N_MODES).omega[1:] / (2 * np.pi)
    return res


def main(argv=None) -> int:
    ap = frame.parser(path_memo=True)
    ap.add_argument("--weights", type=float, nargs="*", default=[4.0, 0.25], help="mass-penalty weights w")
    args, case, out = frame.start(ap, argv, histories=True)
    G0 = start_gains(case, args.path_memo)
    runs = [design(case, None, args.maxiter, out / "histories" / "structure_control_only.sql", G0)]
    for w in args.weights:
        runs.append(design(case, w, args.maxiter, out / "histories" / f"structure_w{w:g}.sql", G0))
    best = min((r for r in runs[1:] if r["cleared"]), key=lambda r: r["J"][0], default=runs[-1])
    chk = fresh_check(case, best)

    # One colour per design in every panel (the legend of the first names them); o cleared, x not cleared.
    fig, (a1, a2, a3) = frame.subplots(1, 3, figsize=(14, 4.2))
    for n, r in enumerate(runs):
        dm = 100 * (r["mass"] - r["mass0"]) / r["mass0"]
        lab = _label(r["weight"])
        style = dict(marker="o" if r["cleared"] else "x", ms=9, ls="none", color=f"C{n}")
        a1.plot(dm, r["J"][0], label=lab + ("" if r["cleared"] else " (not cleared)"), **style)
        a2.plot(dm, min(r["gm_pos_db"]), **style)
        a3.plot(dm, min(abs(r["pm_neg_deg"][1]), r["pm_pos_deg"][0]), **style)
    a1.set_ylabel("J (Eq. 42)")
    a1.legend(fontsize=8)
    a2.set_ylabel("smallest gain margin GM+ [dB]")
    a2.axhline(6.0, color="0.5", ls="--", label="requirement 6 dB")
    a3.set_ylabel("smallest |phase margin| [deg]")
    a3.axhline(60.0, color="0.5", ls="--", label="requirement 60 deg")
    for a in (a1, a2, a3):
        a.set_xlabel("added structural mass [% of the wing]")
        a.grid(alpha=0.3)
    for a in (a2, a3):
        a.legend(fontsize=8)
    title = "AFW-like wing: structure/control trade (SLSQP, FM >= 0.44, GM >= 6 dB, |PM| >= 60 deg)"
    frame.save_figure(fig, out / "structure-trade.png", title)

    lines = [
        "# AFW-like wing: simultaneous structure/control design (beyond the paper)",
        "",
        "Written by `python cases/afw_like/study_structure.py`. G1 = G3 = 0; G2 and G4 designed with the roll",
        "requirement as an equality constraint (elastic L_delta of the current structure); skin gauges of four",
        "spanwise zones (EI, GJ and 30 % of the mass scale with the gauge, 0.5..2) and a leading-edge tip balance",
        "mass (0..5 % of the wing mass) in the fixed modal basis of the baseline wing (Eq. 25-26). SLSQP",
        "minimises J + w (m - m0)/m0 subject to FM >= 0.44 (FM from the lowest instability of any kind, Eq. 10),",
        "GM >= 6 dB and |PM| >= 60 deg on loops 2 and 4 (GM_m in J the KS lower bound of the two gain margins,",
        "rho = 10/dB), each run an optimise - verify - refit loop (`omase.om.optimise_verified`). A design is",
        "cleared by the rule of `omase analyse` on the exact values. Start: the flutter-only path's",
        f"first point stable at q_d (G2 = {G0[1, 0]:.4f}, G4 = {G0[3, 0]:.4f}, baseline structure). State-space values",
        "with the exact frequency-domain ones of the tabulated Q(ik) at the same design [in brackets]:",
        "",
        "| design | G2 | G4 | " + " | ".join(runs[-1]["names"]) + " | added mass | q_f [psi] | lowest instability "
        "[psi] | GM_2 | GM_4 | PM+_2 | PM-_2 | PM+_4 | PM-_4 | J | verified | cleared | converged | SLSQP it. / f / "
        "grad |",
        "|---|---|---|" + "---|" * len(runs[-1]["names"]) + "---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def mex(r, loop, name):
        return frame.margin_cell(r["record"], loop, name, ".1f" if "pm" in name else ".2f")

    for r in runs:
        lab = _label(r["weight"])
        g = r["G_closed"]
        rec = r["record"]
        lines.append(
            f"| {lab} | {g[1]:.4f} | {g[3]:.4f} | " + " | ".join(f"{v:.3f}" for v in r["p"]) + " | "
            f"{100 * (r['mass'] - r['mass0']) / r['mass0']:+.2f} % | "
            f"{frame.pair(rec['q_f'], rec['q_f_exact'], '.3f')} | "
            f"{frame.instability_cell(rec)} | {mex(r, 'TE_in', 'gm_pos_db')} | {mex(r, 'TE_out', 'gm_pos_db')} | "
            f"{mex(r, 'TE_in', 'pm_pos_deg')} | {mex(r, 'TE_in', 'pm_neg_deg')} | {mex(r, 'TE_out', 'pm_pos_deg')} | "
            f"{mex(r, 'TE_out', 'pm_neg_deg')} | {r['J'][0]:.3f} | {'yes' if r['verified'] else 'NO'} | "
            f"{frame.verdict_cell(rec)} | {frame.optimality_cell(r['optimality'])} | "
            f"{r['iterations']} / {r['n_eval']} / {r['n_grad']} |"
        )
    fb, fr = chk["fixed basis"], chk["fresh modes"]
    control_only = runs[0]
    structural = [r for r in runs[1:] if r["cleared"]]
    qr = frame.load("study_min_j").reversal_pressures(case)
    lines += [
        "",
        "Roll requirement held in every run: L = "
        + ", ".join(f"{r['roll']:.2f}" for r in runs)
        + f" lb in s/rad (L_req = {runs[0]['L_req']:.2f}, SLSQP's tolerance).",
        f"The trailing-edge surfaces of the baseline wing reverse at {qr['TE_in']:.3f} psi (TE_in) and "
        f"{qr['TE_out']:.3f} psi (TE_out), below q_d (1 + 0.44) = {1.44 * case.q_design:.2f} psi: past reversal the",
        "roll-rate feedback drives the roll-subsidence root through zero frequency. Control alone (G1 = G3 = 0) "
        + (
            "is cleared."
            if control_only["cleared"]
            else "is not cleared: " + "; ".join(control_only["record"]["reasons"][:2]) + "."
        )
        + (
            f" With the structural variables {len(structural)} of {len(runs) - 1} runs are cleared: the gauges stiffen "
            "the wing, which moves the reversals and the roll instability up, and trade added mass for margins (the "
            "trade plot)."
            if structural
            else " With the structural variables no run is cleared (reasons in the table)."
        ),
        "",
        "Verification rounds of each run:",
        "",
    ]
    lines += frame.rounds_lines((_label(r["weight"]), r) for r in runs)
    lines += [
        "",
        "![trade](structure-trade.png)",
        "",
        "## Check by a fresh modal analysis (the paper's recommendation)",
        "",
        f"The final design ({'the lowest-J run meeting every requirement' if structural else 'the last run'}: "
        f"w = {best['weight']:g}): its FE model (gauges and balance mass applied to the beam), new vibration modes,",
        "new doublet-lattice GAFs and a new automatic fit, at the same gains, beside the fixed-modal-basis prediction",
        "used by the optimiser (each with its exact frequency-domain value [in brackets]):",
        "",
        "| | elastic frequencies [Hz] | q_f [psi] | omega_f [rad/s] | lowest instability [psi] | GM_2 [dB] | "
        "GM_4 [dB] | PM+_2 | PM-_4 | verified | cleared |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, v in (("fixed basis (optimiser)", fb), ("fresh modes (FE, DLM, fit)", fr)):
        lines.append(
            f"| {label} | {', '.join(f'{x:.2f}' for x in v['freq_hz'])} | "
            f"{frame.pair(v['q_f'], v['q_f_exact'], '.3f')} | "
            f"{frame.pair(v['omega_f'], v['omega_f_exact'], '.1f')} | "
            f"{frame.instability_cell(v['record'])} | {frame.pair(v['gm2'], v['gm2_exact'], '.2f')} | "
            f"{frame.pair(v['gm4'], v['gm4_exact'], '.2f')} | {frame.pair(v['pm2'], v['pm2_exact'], '.1f')} | "
            f"{frame.pair(v['pm4'], v['pm4_exact'], '.1f')} | "
            f"{'yes' if v['verified'] else 'NO: ' + '; '.join(v['record']['problems'][:2])} | "
            f"{frame.verdict_cell(v['record'])} |"
        )
    lines += [
        f"| FE modal analysis | {', '.join(f'{x:.2f}' for x in chk['fe_hz'])} | | | | | | | | | |",
        "",
        "Six modes span the baseline wing's deformations well but not every modified one: the differences between",
        "the two rows are the fixed-basis error the paper warns about (the exact values in brackets are the same",
        "check for each row on its own aerodynamics), and the reason to close a design loop with a fresh modal",
        "analysis (and to restart the optimiser from it when they matter).",
        "",
    ]
    return frame.finish(out, "structure", [r["record"] for r in runs], lines, slice(9, None))


if __name__ == "__main__":
    raise SystemExit(main())
