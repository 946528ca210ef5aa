"""Simultaneous structure/control design of the AFW-like wing (beyond the paper).

    python cases/afw_like/study_structure.py [--weights 1] [--maxiter N]   # writes reports/afw_like/structure.md

Design variables: the roll-law gains G2 and G4 (G1 = G3 = 0, the paper's case 2; G2 held to the roll
requirement by an equality constraint, with the elastic L_delta of the current structure, Eq. 40), the
skin gauge of four spanwise zones (scaling bending and torsion stiffness and 30 % of the zone's mass) and
a tip balance mass at the leading edge (up to 5 % of the wing mass), in the multi-design modal basis of
``afw_like_structure.yaml`` (``omase.structure.basis``: 20 vectors spanning the lowest modes of the baseline
and of designs at the bounds; Eq. 25-26 in that fixed basis, one set of doublet-lattice GAFs). SLSQP minimises
``J + w (m - m0)/m0`` (J of Eq. 42, m the structural mass) subject to FM >= 0.44, GM >= 6 dB and |PM| >= 60 deg
on both loops. The control-only problem (structure fixed) is tried first with the same constraints. Every
final structural design is checked by a fresh modal analysis of the modified FE model (new modes, new
doublet-lattice aerodynamics) beside the prediction of the baseline's six modes, as the paper recommends.
"""

from __future__ import annotations

import pickle
import sys
import time
from pathlib import Path

import numpy as np

from omase.case import load_case
from omase.fits import fit_case, load_or_fit
from omase.om.verified import design_record
from omase.outputs import write_atomic
from omase.stability.flutter import flutter
from omase.stability.frequency_domain import FDSystem, exact_flutter, exact_margins
from omase.stability.margins import margins
from omase.statespace import ASEModel
from omase.structure.modification import modified_matrices
from omase.verification import tolerance_of, verify

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.append(str(Path(__file__).resolve().parent))  # study_frame.py, beside this script
import study_frame as frame  # noqa: E402

STRUCTURE_CASE = frame.HERE / "afw_like_structure.yaml"  # the multi-design basis (generate.py)
LOOPS = [(1, 0), (3, 0)]  # TE_in and TE_out on the roll rate
# Agreement with the fresh modal analysis that the issue asks of every final design (q_f, omega_f within 1 %,
# gain margins within 0.5 dB, phase margins within 2 deg): the exact check's own tolerances.
AGREE = {"q": 0.01, "omega": 0.01, "gm": 0.5, "pm": 2.0}
OUT_KEYS = ("G_closed", "q_f", "omega_f", "FM", "gm_pos_db", "gm_neg_db", "pm_pos_deg", "pm_neg_deg", "J")


def _label(weight: float | None) -> str:
    return "control only" if weight is None else f"structure + control, w = {weight:g}"


def start_gains(case, memo: Path | None = None) -> np.ndarray:
    """The start: the flutter-only path's first point stable at q_d (as study_min_j.py starts); ``memo``: the
    path shared within one ``omase design`` run."""
    fp = frame.load("study_flutter_path").shared_path(case, memo)
    return next(p["G"] for p in fp["path"] if p["stable_at_qd"] and p["q_f"] is not None)


def design(
    scase, weight: float | None, maxiter: int, recorder: Path | None = None, G0: np.ndarray | None = None
) -> dict:
    """One SLSQP run on the multi-design-basis case ``scase``: ``weight`` None = control only (structure fixed at
    the baseline), else the mass-penalty weight w with the case's structural variables and bounds."""
    d = scase.design
    spec = frame.load("generate").te_loops_spec(scase) | dict(ks_rho=frame.GM_KS_RHO)
    if weight is not None:
        spec |= dict(struct="case", mass_penalty=float(weight))
    G = (start_gains(scase) if G0 is None else G0).copy()
    t0 = time.perf_counter()
    res = frame.verified_run(
        scase,
        maxiter,
        start={"G": G},
        recorder=recorder,
        objective="J" if weight is None else "J_mass",
        constraints=frame.REQUIREMENTS,
        **spec,
    )
    p = res.problem
    out = frame.values(p, OUT_KEYS) | frame.counts(res)
    out["p"] = np.array(p.get_val("p_struct")).ravel().copy() if weight is not None else d["p0"].copy()
    out["mass"] = float(d["mass0"] + out["p"] @ d["dmass"])
    out["mass0"] = float(d["mass0"] + d["p0"] @ d["dmass"])
    out["Ms"], out["Ks"], out["Bs"] = (np.array(p.get_val(k)).copy() for k in ("Ms", "Ks", "Bs"))
    label = _label(weight)
    out |= dict(
        weight=weight,
        seconds=time.perf_counter() - t0,
        success=bool(res.driver.result.success),
        names=[str(x) for x in d["names"]],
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
            added_mass=out["mass"] / out["mass0"] - 1,
        ),
        optimality=res.optimality,
        rfa=res.rfa,
    )
    out["cleared"] = out["record"]["cleared"]
    p.cleanup()
    return out


# The margins the fresh check compares, by table column: (loop, margin).
MARGINS = {
    "gm2": (LOOPS[0], "gm_pos"),
    "gm4": (LOOPS[1], "gm_pos"),
    "pm2": (LOOPS[0], "pm_pos"),
    "pm4": (LOOPS[1], "pm_neg"),
}


def _elastic_hz(Ms: np.ndarray, Ks: np.ndarray) -> np.ndarray:
    """The five elastic natural frequencies [Hz] (the roll mode left out)."""
    w2 = np.linalg.eigvals(np.linalg.solve(Ms, Ks)).real
    return np.sqrt(np.sort(np.abs(w2)))[1:6] / (2 * np.pi)


def _row(label: str, m, case) -> dict:
    """Flutter and margins of a model (state space, verified) with the exact values of its own tables."""
    f = flutter(m, case.q_max)
    mg = margins(m, case.q_design, loops=LOOPS)
    v = verify(m, f, mg, tolerance_of(case), q_unit="psi")
    ex = {x["actuator"]: x for x in v.loops}
    lp = {x.i: x for x in mg.loops}
    rec = frame.record("structure", label, m, f, mg, v)
    row = {
        "record": rec,
        "q_f": f.q_f,
        "omega_f": f.omega_f,
        "q_f_exact": v.q_f_exact,
        "omega_f_exact": v.omega_f_exact,
        "lowest": rec["lowest_instability"]["q"],
        "lowest_exact": rec["lowest_instability"]["q_exact"],
        "verified": v.ok,
        "freq_hz": _elastic_hz(m.Ms, m.Ks),
    }
    for name, ((i, _), key) in MARGINS.items():
        unit = "db" if key.startswith("gm") else "deg"
        row[name] = getattr(lp[i], key).value
        row[f"{name}_exact"] = ex.get(m.actuators[i].surface, {}).get(f"{key}_{unit}_exact")
    return row


def _exact_row(fresh) -> dict:
    """The exact frequency-domain answer of a fresh case (its own DLM tables, no fit): the reference."""
    sysx = FDSystem.from_case(fresh)
    ex = exact_flutter(sysx, fresh.q_max)
    lowest = min((q for q in (ex.q_f, ex.divergence_q) if q is not None), default=None)
    row = {"q_f_exact": ex.q_f, "omega_f_exact": ex.omega_f, "lowest_exact": lowest, "kind": None}
    if lowest is not None:
        row["kind"] = "flutter" if lowest == ex.q_f else "divergence"
    mg = {}
    if lowest is None or lowest > fresh.q_design:  # margins are those of a loop stable at q_d
        mg = {ij: exact_margins(sysx, fresh.q_design, *ij) for ij in LOOPS}
    for name, (loop, key) in MARGINS.items():
        e = mg.get(loop, {}).get(key)
        row[f"{name}_exact"] = None if e is None else e[0]
    row["freq_hz"] = _elastic_hz(fresh.Ms, fresh.Ks)
    return row


def agreement(row: dict, ref: dict) -> list[str]:
    """What of a row (the exact values of its tables and its verified state-space values) is off the fresh
    analysis's exact answer beyond AGREE; empty when it agrees."""
    off = []
    for src, sfx in (("exact", "_exact"), ("state space", "")):
        for name, key, tol in (
            ("lowest instability", "lowest", AGREE["q"]),
            ("q_f", "q_f", AGREE["q"]),
            ("omega_f", "omega_f", AGREE["omega"]),
        ):
            a, b = row[f"{key}{sfx}"], ref[f"{key}_exact"]
            if (a is None) != (b is None) or (a is not None and abs(a / b - 1) > tol):
                off.append(f"{name} ({src}) {frame.none_or(a, '.4g')} vs {frame.none_or(b, '.4g')}")
        for name in MARGINS:
            tol = AGREE["gm"] if name.startswith("gm") else AGREE["pm"]
            a, b = row[f"{name}{sfx}"], ref[f"{name}_exact"]
            if (a is None) != (b is None) or (a is not None and abs(a - b) > tol):
                off.append(f"{name.upper()} ({src}) {frame.none_or(a, '.2f')} vs {frame.none_or(b, '.2f')}")
    return off


def fresh_check(case, scase, r: dict) -> dict:
    """A final design four ways: the design path (the multi-design basis, what the optimiser saw), the baseline's
    six modes with the same Eq. 25-26 (the fixed basis of before), a fresh modal analysis with six modes (new
    modes, DLM GAFs and an automatic fit) and the reference: a fresh modal analysis with as many modes as the
    basis has vectors, exact on its own DLM tables."""
    gen = frame.load("generate")
    bm = gen.fe_beam(r["p"])
    G = r["G_closed"].reshape(case.G.shape)
    six, _, _, _ = gen.structural_basis()
    Ms6, Ks6, Mc6 = modified_matrices(six, r["p"])
    rows = {
        "path": _row(
            "design path", ASEModel.from_case(scase, r["rfa"]).with_(Ms=r["Ms"], Ks=r["Ks"], Bs=r["Bs"], G=G), scase
        ),
        "six": _row("baseline modes", ASEModel.from_case(case, load_or_fit(case)).with_(Ms=Ms6, Ks=Ks6, G=G), case),
    }
    fresh6 = gen.afw_like(bm=bm)
    fresh6.G, fresh6.q_design, fresh6.q_max = G, case.q_design, case.q_max
    rows["fresh6"] = _row("fresh six modes", ASEModel.from_case(fresh6, fit_case(fresh6)), fresh6)
    fresh = gen.afw_like(bm=bm, n_modes=scase.n)
    fresh.G, fresh.q_design, fresh.q_max = G, case.q_design, case.q_max
    rows["fresh"] = _exact_row(fresh)
    rows["off"] = {key: agreement(rows[key], rows["fresh"]) for key in ("path", "six", "fresh6")}
    return rows


def main(argv=None) -> int:
    # 100 SLSQP iterations per round: the w = 0.25 run needs 76-80 to converge (at 30 it stopped on the limit with
    # KKT 4e-2 and PM-_4 -58.96 deg exact, not cleared; the sweep's last-digit changes moved 76 to 80, at the 80 limit
    # of before), so the limit leaves room; the others end before either way (20-32 and 60-62 iterations).
    ap = frame.parser(maxiter=100, path_memo=True)
    ap.add_argument("--weights", type=float, nargs="*", default=[4.0, 0.25], help="mass-penalty weights w")
    ap.add_argument(
        "--no-control-only", action="store_true", help="leave out the control-only run (default: it runs first)"
    )
    ap.add_argument(
        "--save",
        type=Path,
        default=None,
        help="write the runs and their fresh checks to this pickle instead of the report (a part of the study, "
        "for `omase design` to run on two workers)",
    )
    ap.add_argument(
        "--merge", type=Path, nargs="+", default=None, help="write the report of the parts saved with --save"
    )
    args, case, out = frame.start(ap, argv, histories=True)
    scase = load_case(STRUCTURE_CASE)
    if args.merge:
        runs, checks = [], []
        for f in args.merge:
            with open(f, "rb") as fh:
                part = pickle.load(fh)
            runs += part["runs"]
            checks += part["checks"]
            G0 = part["G0"]
        # The control-only run first, then the structural runs in the order of the parts and their weights.
        runs.sort(key=lambda r: r["weight"] is not None)
        return report(case, scase, G0, runs, checks, out)
    G0 = start_gains(case, args.path_memo)
    runs = []
    if not args.no_control_only:
        runs.append(design(scase, None, args.maxiter, out / "histories" / "structure_control_only.sql", G0))
    for w in args.weights:
        runs.append(design(scase, w, args.maxiter, out / "histories" / f"structure_w{w:g}.sql", G0))
    checks = [(r, fresh_check(case, scase, r)) for r in runs if r["weight"] is not None]
    if args.save is not None:
        write_atomic(args.save, lambda fh: pickle.dump({"runs": runs, "checks": checks, "G0": G0}, fh))
        return 0
    return report(case, scase, G0, runs, checks, out)


def report(case, scase, G0: np.ndarray, runs: list[dict], checks: list[tuple], out: Path) -> int:
    """The trade plot and the report of the runs (the control-only run first) and their fresh checks, from the
    start gains ``G0``."""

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
        "mass (0..5 % of the wing mass) in the multi-design modal basis of `afw_like_structure.yaml`",
        f"({scase.n} vectors spanning the modes of the baseline and of designs at the bounds, Eq. 25-26 in it;",
        "docs/structure.md). SLSQP",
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
        "Every final structural design four ways, at its gains: the design path (the multi-design basis the",
        f"optimiser used: {scase.n} vectors, Eq. 25-26, the case's fit), the baseline's six modes with the same",
        "Eq. 25-26 (the fixed basis of before, its own fit), a fresh modal analysis with six modes (the FE model",
        "at the design, new modes, new doublet-lattice GAFs, a new automatic fit) and the reference: a fresh modal",
        f"analysis with {scase.n} modes, exact on its own DLM tables (no fit). State-space values with the exact",
        "ones of each row's own tables [in brackets]; the agreement column compares a row (its exact and its",
        "state-space values) with the reference: lowest instability, q_f and omega_f within 1 %, gain margins",
        "within 0.5 dB, phase margins within 2 deg.",
        "",
        "| design | model | elastic frequencies [Hz] | lowest instability [psi] | q_f [psi] | omega_f [rad/s] | "
        "GM_2 [dB] | GM_4 [dB] | PM+_2 | PM-_4 | verified | agrees with the reference |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r, chk in checks:
        for key, label in (
            ("path", f"design path ({scase.n}-vector basis)"),
            ("six", "baseline modes (6, Eq. 25-26)"),
            ("fresh6", "fresh modes (6: FE, DLM, fit)"),
            ("fresh", f"reference: fresh modes ({scase.n}, exact)"),
        ):
            v = chk[key]
            hz = ", ".join(f"{x:.2f}" for x in v["freq_hz"])
            if key == "fresh":
                lowest = "none" if v["lowest_exact"] is None else f"[{v['lowest_exact']:.3f}] ({v['kind']})"
                cells = [
                    lowest,
                    f"[{frame.none_or(v['q_f_exact'], '.3f')}]",
                    f"[{frame.none_or(v['omega_f_exact'], '.1f')}]",
                ]
                cells += [
                    f"[{frame.none_or(v[f'{n}_exact'], '.2f' if 'gm' in n else '.1f')}]"
                    for n in ("gm2", "gm4", "pm2", "pm4")
                ]
                tail = ["(exact)", "-"]
            else:
                cells = [
                    frame.instability_cell(v["record"]),
                    frame.pair(v["q_f"], v["q_f_exact"], ".3f"),
                    frame.pair(v["omega_f"], v["omega_f_exact"], ".1f"),
                ]
                cells += [
                    frame.pair(v[n], v[f"{n}_exact"], ".2f" if "gm" in n else ".1f")
                    for n in ("gm2", "gm4", "pm2", "pm4")
                ]
                off = chk["off"][key]
                tail = [
                    "yes" if v["verified"] else "NO: " + "; ".join(v["record"]["problems"][:1]),
                    "yes" if not off else "NO: " + "; ".join(off[:3]),
                ]
            lines.append(f"| {_label(r['weight'])} | {label} | {hz} | " + " | ".join(cells + tail) + " |")
    agreed = sum(1 for _, chk in checks if not chk["off"]["path"])
    agreed_six = sum(1 for _, chk in checks if not chk["off"]["six"])
    lines += [
        "",
        f"The design path agrees with the reference at {agreed} of {len(checks)} final designs; the baseline's six",
        f"modes at {agreed_six} of {len(checks)}. The multi-design basis spans",
        "the modes of designs at the bounds of the structural variables, so Eq. 25-26 stay a Rayleigh-Ritz",
        "reduction of the FE model that follows the structure across the design box (docs/structure.md: the method,",
        "its cost and where it stops being valid); a fresh six-mode analysis carries its own modal truncation.",
        "",
    ]
    return frame.finish(out, "structure", [r["record"] for r in runs], lines, slice(9, None))


if __name__ == "__main__":
    raise SystemExit(main())
