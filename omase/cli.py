"""Command line: ``omase analyse | flutter | margins | sensitivities | fit | rootlocus | import-nastran | sweep |
bench | design`` (docs/conventions.md).

Human output is an aligned table with units; ``--json`` prints exactly the contract. Every state-space
answer is checked against the exact frequency-domain solution of the tabulated Q(ik) unless
``--no-verify``: the tables show the exact value and the difference beside each state-space value, a
failed check is a warning on stderr that names the quantity, both values and what to do. Exit status 0
on success, 2 on bad input (one line naming the file and field or the option), 1 on a numerical failure,
3 when a clearance command (analyse, sweep, design) ran to the end but the case does not meet its
requirements or its answer could not be verified.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from . import __version__
from .errors import CaseError, ConvergenceError

# The commands import what they use inside their own functions: `omase --help` and a bad option answer without
# loading scipy, matplotlib or OpenMDAO. Elsewhere a function imports only an optional dependency (PanelAero,
# pyNastran, dask, pyarrow, matplotlib) or, in the OpenMDAO plugin's command and report, this module and the plots.

UNITS = {
    "SI": {"q": "Pa", "V": "m/s", "rho": "kg/m^3"},
    "in-lb-s": {"q": "psi", "V": "in/s", "rho": "lb-s^2/in^4"},
}
EXIT_NOT_CLEARED = 3


def _eprint(msg: str) -> None:
    print(msg, file=sys.stderr)


class _Progress:
    """Eigen-solution counter on stderr, only when stderr is a terminal."""

    def __init__(self, label: str):
        self.label = label
        self.on = sys.stderr.isatty()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        if self.on and done % 5 == 0:
            sys.stderr.write(f"\r{self.label}: {done} eigen-solutions ({total} sweep points)   ")
            sys.stderr.flush()
            self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\r" + " " * 70 + "\r")
            sys.stderr.flush()


def _fmt(v, spec: str = ".6g") -> str:
    return "-" if v is None else format(v, spec)


def _table(rows: list[tuple]) -> str:
    """Aligned columns; a row's last cell is not padded (so a long note does not widen the table)."""
    ncol = max(len(r) for r in rows)
    widths = [max([len(str(r[i])) for r in rows if len(r) > i + 1] or [0]) for i in range(ncol)]
    lines = []
    for r in rows:
        cells = [f"{str(c):<{widths[i]}}" if i < len(r) - 1 else str(c) for i, c in enumerate(r)]
        lines.append("  " + "  ".join(cells).rstrip())
    return "\n".join(lines)


def _load(path: str):
    from .case import load_case

    return load_case(path)


def _float_option(value, option: str, positive: bool = True) -> float | None:
    """A numeric option: finite (and positive), else exit 2 naming the option."""
    if value is None:
        return None
    if not math.isfinite(value) or (positive and value <= 0):
        raise CaseError(option, "", f"must be {'positive and ' if positive else ''}finite, got {value}")
    if abs(value) > 1e30 or (positive and value < 1e-30):
        raise CaseError(option, "", f"{value:g} is outside the magnitudes omase works with (1e-30 .. 1e30)")
    return float(value)


def _workers_option(value: int, option: str) -> int:
    """A number of worker processes: 1 to sweep.MAX_WORKERS (a larger one would fork until the process limit)."""
    from .sweep import MAX_WORKERS

    if not 1 <= value <= MAX_WORKERS:
        raise CaseError(option, "", f"must be a number of worker processes, 1 to {MAX_WORKERS}; got {value}")
    return value


def _density_option(value, case) -> float | None:
    """``--density``: a positive finite number no denser than any fluid (in the case's units)."""
    from .case import density_value

    v = _float_option(value, "--density")
    return None if v is None else density_value("--density", "", v, case.units)


def _warn_verification(v, case, model=None, **question) -> None:
    """Each failed check on stderr, then what to do."""
    from .analysis import advice

    if v.ok or not v.checked:
        if not v.checked and v.reason and "--no-verify" not in v.reason:
            _eprint(f"omase: warning: not verified: {v.reason}")
        return
    for p in v.problems:
        _eprint(f"omase: warning: {p}")
    if v.only_beyond_tables:  # no refit can help: the tables stop below those roots
        _eprint("omase: warning: the answer above is not verified: the exact solution does not reach those roots")
        return
    _eprint(f"omase: warning: the answer above disagrees with the exact solution; {advice(case, model, **question)}")


def _verified_line(v, what: str) -> str:
    if not v.checked:
        return v.reason or "not verified"
    tol = v.tolerance
    if v.ok:
        return (
            f"ok: {what} within {100 * tol['q_f']:g} % (q_f) and {100 * tol['omega_f']:g} % (omega_f) of the exact "
            "solution, nothing missed"
            if what == "flutter"
            else f"ok: within {tol['gm_db']:g} dB and {tol['pm_deg']:g} deg of the exact broken-loop margins"
        )
    if v.only_beyond_tables:
        return "NOT verified: roots beyond the tabulated reduced frequencies (see the warnings)"
    return f"FAILED ({len(v.problems)} disagreement(s) with the exact solution, see the warnings)"


def _diff(a, b, rel: bool = True) -> str:
    if a is None or b is None:
        return "" if a is None and b is None else "(one solution only)"
    d = 100 * (a / b - 1) if rel else a - b
    if rel and not b:
        return ""
    d = 0.0 if abs(d) < 5e-4 else d  # no "-0.000"
    return f"{d:+.3f} %" if rel else f"{d:+.3f}"


def cmd_flutter(args) -> int:
    from .analysis import checked, flutter_of, model_of, require, unstable_at_start_json

    case = _load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    density = _density_option(args.density, case)
    model = model_of(case, _eprint)
    prog = _Progress("flutter sweep")
    try:
        res = flutter_of(model, q_max, density, progress=prog)
    finally:
        prog.close()
    v = checked(case, model, res, None, not args.no_verify)
    js = res.to_json() | {"unstable_at_start": unstable_at_start_json(res), "verification": v.to_json()}
    _warn_verification(v, case, model, density=density, q_max=q_max)
    if args.json:
        print(json.dumps(js))
        return 0
    u = UNITS[case.units]
    print(
        f"{case.name}: flutter, q in (0, {q_max:g}] {u['q']}"
        + (f", matched point at density {density:g} {u['rho']}" if density else f", V = {res.V:g} {u['V']}")
    )
    from .verification import start_roots

    k_max = float(case.k[-1])
    start_elastic = [lam for lam, rigid, k in start_roots(res, k_max) if not rigid and k <= k_max]
    if start_elastic:
        print(
            f"  UNSTABLE already at the smallest q analysed ({res.sweep.t[0]:.4g}"
            f"{' ' + u['V'] if density else ' ' + u['q']}): no flutter margin; q_f below is the lowest crossing "
            "after that"
        )
    elif res.q_f is None:
        print("  no flutter below q_max")
    hdr = ("", "state space", "exact (tabulated Q)", "difference") if v.checked else ("", "state space")
    rows: list[tuple] = [hdr]

    def row(name, ss, ex, unit, spec=".6g", rel=True):
        a = f"{_fmt(ss, spec)} {unit}".strip() if ss is not None else "none"
        if not v.checked:
            return (name, a)
        b = f"{_fmt(ex, spec)} {unit}".strip() if ex is not None else "none"
        return (name, a, b, _diff(ss, ex, rel))

    if density is not None:
        rows.append(row("V_f", res.V_f, v.V_f_exact, u["V"]))
    rows.append(row("q_f", res.q_f, v.q_f_exact, u["q"]))
    rows.append(row("omega_f", res.omega_f, v.omega_f_exact, "rad/s"))
    hz = res.omega_f / (2 * math.pi) if res.omega_f else None
    rows.append(("f_f", f"{_fmt(hz, '.4g')} Hz" if hz else "-"))
    rows.append(("k_f", _fmt(res.k_f, ".4f")))
    rows.append(("mode", "-" if res.mode is None else (model.modes[res.mode] if model.modes else str(res.mode))))
    rows.append(row("divergence_q", res.divergence_q, v.divergence_q_exact if v.checked else None, u["q"]))
    rows.append(("verification", _verified_line(v, "flutter")))
    for lam0, rigid, k in start_roots(res, k_max):
        what = "rigid-body (flight-mechanics) root" if rigid else "root"
        beyond = f" (k = {k:.3g} beyond the tabulated k <= {k_max:g}: the fit's extrapolation)" if k > k_max else ""
        rows.append(
            ("note", f"{what} {lam0.real:.4g}{lam0.imag:+.4g}i 1/s unstable at the smallest q analysed{beyond}")
        )
    print(_table(rows))
    if res.crossings:
        print("  crossings (state space):")
        print(f"    {'q [' + u['q'] + ']':>14}  {'omega [rad/s]':>14}  direction")
        for c in res.crossings:
            print(f"    {c.t:14.6g}  {c.omega:14.6g}  {c.direction}")
    if v.missed:
        print("  exact destabilising crossings the state space missed:")
        for m in v.missed:
            print(f"    {m['q']:14.6g}  {m['omega']:14.6g}  unstable")
    return 0


MARGINS = (("gm_pos", "db", "GM"), ("gm_neg", "db", "GM"), ("pm_pos", "deg", "PM"), ("pm_neg", "deg", "PM"))


def _margin_cells(lp, ex: dict | None, requirements: dict | None = None) -> list[str]:
    """The four margins of a loop, each with its exact value [in brackets] when checked. Without
    ``requirements``: value and frequency in separate cells (the margins table); with them: one cell each,
    ``value at omega rad/s``, marked ``(low)`` below the requirement (the clearance summary)."""
    cells = []
    for key, unit, req in MARGINS:
        m = getattr(lp, key)
        spec = ".3f" if unit == "db" and requirements is None else ".2f"
        if requirements is None:
            cell = _fmt(m.value, spec)
        else:
            low = m.value is not None and abs(m.value) < requirements[req]
            cell = "none" if m.value is None else f"{m.value:.2f} at {m.omega:.4g} rad/s" + (" (low)" if low else "")
        if ex is not None:
            e = ex.get(f"{key}_{unit}_exact")
            cell += f" [{_fmt(e, spec) if requirements is None else ('none' if e is None else format(e, '.2f'))}]"
        cells += [cell, _fmt(m.omega, ".5g")] if requirements is None else [cell]
    return cells


def cmd_margins(args) -> int:
    from .analysis import checked, model_of, require
    from .stability.margins import margins

    case = _load(args.case)
    q_d = require(case, args.q_design, "q_design", "--q-design")
    if not case.actuators:
        raise CaseError(case.file, "control", "missing: an open-loop case has no loops to take margins of")
    model = model_of(case, _eprint)
    res = margins(model, q_d)
    fr = None
    if not args.no_verify:
        from .stability.flutter import flutter

        # The exact nominal stability at q_d comes from the flutter crossings below it.
        fr = flutter(model, max(q_d * 1.5, case.q_max or 0.0))
    v = checked(case, model, fr, res, not args.no_verify)
    dres, ditems = None, []
    if args.disk:
        from .stability.disk import check_skew, disk_analysis
        from .verification import check_disk

        dres = disk_analysis(model, q_d, sigma=check_skew(args.skew, "--skew"))
        if v.checked:
            ditems, dprob = check_disk(model, dres, v.tolerance)
            v.problems += dprob
            v.ok = v.ok and not dprob
    _warn_verification(v, case, model, q_design=q_d)
    if args.json:
        js = res.to_json() | {"verification": v.to_json()}
        if dres is not None:
            js["disk"] = _disk_json(dres, model, ditems)
        print(json.dumps(js))
        return 0
    u = UNITS[case.units]
    print(f"{case.name}: stability margins at q_d = {q_d:g} {u['q']} (loop broken at one gain, others closed)")
    if not res.stable:
        print("  the nominal closed loop is UNSTABLE at q_d: margins are not defined")
    print(
        f"  {'loop':<24} {'gain':>10} {'GM+ [dB]':>18} {'at rad/s':>9} {'GM- [dB]':>18} {'at rad/s':>9} "
        f"{'PM+ [deg]':>18} {'at rad/s':>9} {'PM- [deg]':>18} {'at rad/s':>9}"
    )
    by = {(x["actuator"], x["sensor"]): x for x in v.loops} if v.checked else {}
    for lp in res.loops:
        c = _margin_cells(lp, by.get((lp.actuator, lp.sensor)) if v.checked else None)
        print(
            f"  {lp.actuator + ' <- ' + lp.sensor:<24} {lp.gain:>10.4g} {c[0]:>18} {c[1]:>9} {c[2]:>18} "
            f"{c[3]:>9} {c[4]:>18} {c[5]:>9} {c[6]:>18} {c[7]:>9}"
        )
    print("  '-': no crossing in the searched range (gain 0.01x..100x, phase +-180 deg)")
    print("  [exact]: the broken-loop margin of the tabulated Q(ik)" if v.checked else f"  {v.reason}")
    if dres is not None:
        _print_disk(dres, model, ditems, u)
    if not res.stable and v.checked and v.ok:
        print("  verification: ok: the exact solution has the closed loop unstable at q_d too")
    else:
        print(f"  verification: {_verified_line(v, 'margins')}")
    return 0


def _disk_json(dres, model, items: list[dict]) -> dict:
    """The ``disk`` object with the exact disk sizes beside each (``alpha_exact``, null when not checked)."""
    js = dres.to_json(model)
    ex = {x["loop"]: x for x in items}
    for lp in js["loops"]:
        lp["alpha_exact"] = ex.get(f"loop {lp['actuator']}", {}).get("alpha_exact")
    if js["multiloop"] is not None:
        js["multiloop"]["alpha_exact"] = ex.get("all loops at once", {}).get("alpha_exact")
    return js


def _print_disk(dres, model, items: list[dict], u: dict) -> None:
    names = [a.surface for a in model.actuators]
    print(
        f"disk margins at q_d = {dres.q_design:g} {u['q']}, skew {dres.sigma:g} (loops broken at the actuator "
        "commands; [exact] from the tabulated Q(ik)):"
    )
    if not dres.stable:
        print("  the nominal closed loop is UNSTABLE at q_d: no disk margin")
        return
    ex = {x["loop"]: x for x in items}

    def row(label, d, key):
        e = ex.get(key, {}).get("alpha_exact")
        gm = "inf" if d.gm_hi_db is None else f"{d.gm_hi_db:.2f}"
        lo = "-inf" if d.gm_lo_db is None else f"{d.gm_lo_db:.2f}"
        pm = "any" if d.pm_deg is None else f"{d.pm_deg:.2f}"
        tail = "" if e is None else f" [{e:.4f}]"
        print(
            f"  {label:<28} alpha {d.alpha:.4f}{tail}  gain {lo} .. {gm} dB  phase +-{pm} deg  at {d.omega:.4g} rad/s"
        )

    for d in dres.loops:
        row(f"loop {names[d.loop]}", d, f"loop {names[d.loop]}")
    if dres.multi is not None:
        row("all loops at once (mu bound)", dres.multi, "all loops at once")


def cmd_sensitivities(args) -> int:
    from .analysis import checked, model_of, require, sensitivity_results

    case = _load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    q_d = args.q_design if args.q_design is not None else case.q_design
    if q_d is not None:
        q_d = require(case, args.q_design, "q_design", "--q-design")
    model = model_of(case, _eprint)
    out, fr, mr = sensitivity_results(model, q_max, q_d)
    v = checked(case, model, fr, mr, not args.no_verify)
    out["verification"] = v.to_json()
    _warn_verification(v, case, model, q_max=q_max, q_design=q_d)
    if args.json:
        print(json.dumps(out))
        return 0
    u = UNITS[case.units]
    print(f"{case.name}: analytic sensitivities (Eq. 18-19, 31-39) of the state-space model")
    print(
        f"  q_f = {_fmt(out['q_f'])} {u['q']}, omega_f = {_fmt(out['omega_f'])} rad/s"
        + (f", margins at q_d = {q_d:g} {u['q']}" if q_d else "")
    )
    print(f"  verification of the point they are taken at: {_verified_line(v, 'flutter')}")
    outputs = list(out["d"])
    if not outputs:
        print("  no flutter below q_max and no margins: nothing to differentiate")
        return 0
    names = list(out["d"][outputs[0]])
    w = max(len(n) for n in names)
    print("  " + f"{'d(row)/d(column)':<{w}}" + "".join(f" {o:>16}" for o in outputs))
    for n in names:
        print("  " + f"{n:<{w}}" + "".join(f" {out['d'][o].get(n, float('nan')):>16.6g}" for o in outputs))
    return 0


def cmd_fit(args) -> int:
    import numpy as np

    from .fits import fit_case, is_auto, save_fit, stored_fit_path
    from .outputs import case_files, target
    from .plots import rfa_fit

    case = _load(args.case)
    fit_path = stored_fit_path(case)
    protected = [p for p in case_files(case)]
    target(fit_path, "aerodynamics.rfa.fit", protected)
    png = target(Path(args.png) if args.png else fit_path.with_suffix(".png"), "--png", protected + [fit_path])
    auto = True if args.auto else (False if args.manual else is_auto(case))

    def progress(n_lags, k_top, ok):
        if not args.json:
            _eprint(f"omase fit: {n_lags} lags, k <= {k_top:.4g}: {'verified' if ok else 'not within tolerance'}")

    rfa = fit_case(case, auto=auto, progress=progress)
    path = save_fit(case, rfa)
    Q = np.concatenate([case.Qs, case.Qc], axis=2)
    names = (case.modes or [f"mode {i}" for i in range(case.n)]) + list(case.surfaces)
    prov = json.loads(rfa.provenance) if rfa.provenance else {}
    rfa_fit(case.k, Q, rfa, png, names, critical_k=prov.get("critical_k"))
    if args.json:
        print(
            json.dumps(
                {
                    "method": rfa.method,
                    "auto": bool(prov.get("auto", False)),
                    "lags": rfa.lags.tolist(),
                    "n_states": rfa.n_states,
                    "iterations": rfa.iterations,
                    "weighted_error": float(rfa.history[-1]),
                    "error": rfa.error.tolist(),
                    "fit": str(path),
                    "png": str(png),
                    "verified": prov.get("met") if prov else None,
                    "critical_k": prov.get("critical_k"),
                    "tolerance": prov.get("tolerance"),
                    "conditions": prov.get("conditions"),
                }
            )
        )
        return 0 if not prov or prov.get("met") else EXIT_NOT_CLEARED
    print(
        f"{case.name}: {rfa.method} fit, lags {', '.join(f'{g:.4g}' for g in rfa.lags)} "
        f"({rfa.n_states} aerodynamic states), {rfa.iterations} iterations"
    )
    if prov:
        ch = prov["chosen"]
        print(
            f"  automatic: fitted for k <= {ch['k_max']:.4g}, exact at k = 0"
            + (
                ", slopes of the rigid-body columns exact at k = 0"
                if np.any(np.max(np.abs(case.Ks), axis=0) == 0)
                else ""
            )
            + ", weighted points at the critical reduced frequencies "
            + ", ".join(f"{k:.4g}" for k in prov["critical_k"])
        )
        conds = "; ".join(c["label"] for c in prov["conditions"])
        tol = prov["tolerance"]
        if prov["met"]:
            print(
                f"  verified against the exact solution ({conds}): q_f, omega_f within {100 * tol['q_f']:g} %, margins "
                f"within {tol['gm_db']:g} dB / {tol['pm_deg']:g} deg, nothing missed "
                f"({len(prov['tried'])} fit(s) tried)"
            )
        else:
            print(
                f"  NOT within the tolerance after {len(prov['tried'])} fits "
                f"(up to {max(t['n_lags'] for t in prov['tried'])} lags); the best one is stored:"
            )
            for p in prov["problems"][:8]:
                print(f"    {p}")
    else:
        print(
            f"  manual: weighted error {rfa.history[0]:.4e} -> {rfa.history[-1]:.4e}; exact at k = 0"
            + (f" and k = {', '.join(f'{x:g}' for x in rfa.exact_k)}" if rfa.exact_k.size else "")
            + " (not verified: `omase flutter` and `omase margins` check it)"
        )
    print(
        "  error per term, max_k |Q~ - Q| / max_k |Q| over the fitted range "
        "(rows: modes, columns: modes then surfaces):"
    )
    w = max(len(nm) for nm in names)
    print("  " + " " * w + "".join(f" {nm[:10]:>10}" for nm in names))
    for i in range(case.n):
        print("  " + f"{names[i]:<{w}}" + "".join(f" {rfa.error[i, j]:>10.3%}" for j in range(Q.shape[2])))
    print(f"  stored: {path}\n  picture: {png}")
    if prov and not prov["met"]:
        _eprint(
            "omase: warning: the automatic fit did not meet the tolerance; "
            "raise aerodynamics.rfa.max_lags or the tolerance"
        )
        return EXIT_NOT_CLEARED
    return 0


def cmd_rootlocus(args) -> int:
    from .analysis import model_of, require
    from .fits import stored_fit_path
    from .outputs import case_files, target
    from .plots import damping_frequency, root_locus
    from .stability.flutter import flutter, matched_flutter

    case = _load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    density = _density_option(args.density, case)
    _float_option(args.max_omega, "--max-omega")
    if not 2 <= args.n_q <= 10000:
        raise CaseError("--n-q", "", f"expected 2 .. 10000 sweep points, got {args.n_q}")
    protected = case_files(case) + [stored_fit_path(case)]
    out = Path(args.output) if args.output else Path(case.directory) / f"{case.path.stem}-rootlocus.png"
    target(out, "-o", protected)
    if args.vg:
        target(args.vg, "--vg", protected + [out])
    model = model_of(case, _eprint)
    prog = _Progress("root-locus sweep")
    try:
        if density is not None:
            res = matched_flutter(model, density, q_max, n_v=args.n_q, progress=prog)
        else:
            res = flutter(model, q_max, n_q=args.n_q, progress=prog)
    finally:
        prog.close()
    u = UNITS[case.units]
    root_locus(
        res,
        out,
        title=f"{case.name}: closed-loop root loci, q up to {q_max:g} {u['q']}",
        q_unit=u["q"],
        max_omega=args.max_omega,
    )
    print(f"root loci: {out}")
    if args.vg:
        damping_frequency(
            res, args.vg, title=f"{case.name}: damping and frequency", q_unit=u["q"], v_unit=u["V"], rho_unit=u["rho"]
        )
        print(f"damping/frequency: {args.vg}")
    if res.q_f is not None:
        print(
            f"flutter: q_f = {res.q_f:.6g} {u['q']}, omega_f = {res.omega_f:.6g} rad/s "
            "(state space; `omase flutter` verifies it)"
        )
    else:
        print("no flutter below q_max")
    return 0


def cmd_import_nastran(args) -> int:
    """Import a SOL 145 run: QHH (OP4), generalized mass/stiffness (f06), Machs and k (deck); fit and verify."""
    import shutil

    from .case import load_case, save_case
    from .fits import fit_case, is_auto
    from .nastran import import_nastran
    from .outputs import publish_case, staging_folder, target

    out = target(args.output, "-o", [args.deck, args.op4, args.f06])
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise CaseError("-o", "", f"the case to write is a YAML file (its data go beside it); got {args.output}")
    if args.n_lags is not None and not 1 <= args.n_lags <= 30:
        raise CaseError("--n-lags", "", f"expected 1..30 lag roots, got {args.n_lags}")
    if args.k_max is not None:
        _float_option(args.k_max, "--k-max")
    case = import_nastran(
        args.deck, args.op4, args.f06, args.mach, units=args.units, velocity=_float_option(args.velocity, "--velocity")
    )
    manual = args.n_lags is not None or args.k_max is not None or args.exact_k
    if manual:
        case.rfa = {"method": "minimum-state", "auto": False, "n_lags": args.n_lags or 6, "k_max": args.k_max or 2.0}
        if args.exact_k:
            case.rfa["exact_k"] = list(args.exact_k)
    else:
        case.rfa = {"method": "minimum-state", "auto": True}
    # Validate and fit in a scratch folder first: a failure leaves the user's files as they were.
    tmp = staging_folder(out.parent)
    try:
        staged = save_case(case, tmp / out.name)
        staged_case = load_case(staged)
        rfa = fit_case(staged_case, progress=None)
        from .fits import save_fit

        save_fit(staged_case, rfa)
        final = publish_case(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    case = load_case(final)
    prov = json.loads(rfa.provenance) if rfa.provenance else {}
    n_rigid = int(sum(1 for v in case.Ks.diagonal() if v == 0.0))
    fit_line = f"{rfa.method}, {rfa.lags.size} lags"
    if prov:
        fit_line += f", automatic (k <= {prov['chosen']['k_max']:.4g}), " + (
            "verified against the exact solution" if prov["met"] else "NOT within the tolerance"
        )
    else:
        fit_line += f", fitted for k <= {case.rfa['k_max']:g} as asked (not verified until analysed)"
    print(f"{case.name}")
    print(
        _table(
            [
                ("case", str(final)),
                ("modes", f"{case.n} ({n_rigid} rigid-body)"),
                ("reduced frequencies", f"{case.k.size} ({case.k[0]:g} ... {case.k[-1]:g}), b = {case.b:g}"),
                ("structural damping", "TABDMP1 (SDAMP)" if case.has_Bs else "none (no SDAMP in the case control)"),
                ("RFA", fit_line),
            ]
        )
    )
    if is_auto(case) and prov and not prov["met"]:
        for p in prov["problems"][:5]:
            _eprint(f"omase: warning: {p}")
    return 0


def cmd_sweep(args) -> int:
    """Run a sweep spec; one progress line per finished tenth on stderr, a summary or JSON on stdout."""
    from .sweep import load_spec, run_sweep

    spec = load_spec(args.spec)
    if args.executor:
        spec.executor = args.executor
    if args.workers is not None:
        spec.workers = _workers_option(args.workers, "--workers")
    if args.scheduler:
        spec.executor, spec.scheduler = "dask", args.scheduler
    if args.no_verify:
        spec.without_verification()
    n = len(spec.tasks)
    step = max(1, n // 10)
    t0 = time.perf_counter()

    def progress(i, total):
        if i % step == 0 or i == total:
            _eprint(f"omase sweep: {i}/{total} conditions ({time.perf_counter() - t0:.1f} s)")

    _eprint(f"omase sweep: {n} conditions on {spec.executor} ({spec.workers} workers)")
    rows = run_sweep(spec, progress, resume=args.resume)
    bad = [r for r in rows if r["error"]]
    cleared = sum(bool(r["cleared"]) for r in rows)
    unverified = sum(1 for r in rows if not r["error"] and r.get("verified") is False)
    if args.json:
        print(json.dumps({"rows": rows}, default=float))
    else:
        print(f"{n} conditions: {cleared} cleared, {n - cleared - len(bad)} not cleared, {len(bad)} failed")
        if unverified:
            print(f"  {unverified} condition(s) whose state-space answer the exact solution contradicts (not cleared)")
        for r in bad:
            print(f"  FAILED {Path(r['case']).name} q_d={r['q_design']} gains={r['gains']}: {r['error']}")
        if spec.output is not None:
            print(f"table: {spec.output}")
        if spec.plot is not None:
            print(f"plot: {spec.plot}")
    if bad:
        _eprint(f"omase sweep: {len(bad)} of {n} conditions failed")
    return EXIT_NOT_CLEARED if (bad or cleared < n) else 0


def cmd_bench(args) -> int:
    """Run the benchmarks (progress on stderr); JSON or a summary on stdout; the report for full runs."""
    from .bench import report, run
    from .outputs import target, write_atomic_text

    root = Path(args.root).resolve()
    if not (root / "cases" / "afw_like" / "afw_like.yaml").is_file():
        raise CaseError(str(root), "--root", "not an omase checkout (cases/afw_like/afw_like.yaml missing)")
    path = args.report or (None if args.quick else str(root / "reports" / "benchmarks.md"))
    if path:
        target(path, "--report")
    t0 = time.perf_counter()
    res = run(root, args.quick, lambda msg: _eprint(f"omase bench [{time.perf_counter() - t0:5.0f} s] {msg}"))
    res["seconds"] = time.perf_counter() - t0
    if path:
        write_atomic_text(path, report(res))
    if args.json:
        print(json.dumps(res, default=float))
    else:
        print(
            f"eigen-solutions per flutter point: {res['eig_per_flutter_point']:.0f} (bisection "
            f"{res['bisection_eig_per_flutter_point']:.0f})"
        )
        print("gradient / FD ratio: " + ", ".join(f"N={k}: {v:.3g}" for k, v in res["grad_vs_fd_ratio"].items()))
        print(
            "flutter+margins+gradients [s]: "
            + ", ".join(f"n={k}: {v:.2f}" for k, v in res["flutter_grad_seconds"].items())
        )
        if "verification" in res:
            vr = res["verification"]
            print(
                f"verification / one flutter solve: {vr['ratio_verify']:.1f}; automatic fit / one flutter solve: "
                f"{vr['ratio_autofit']:.0f}"
            )
        print(f"design study: {res['design_seconds']:.0f} s" + (f"; report {path}" if path else ""))
    return 0


def bundled_study() -> Path | None:
    """The AFW-like study that ships with omase: beside the installed package (a checkout or an editable
    install) or in the current folder."""
    here = Path(__file__).resolve().parent
    for root in (here.parent, Path.cwd()):
        cand = root / "cases" / "afw_like"
        if (cand / "design.py").is_file():
            return cand
    return None


def cmd_design(args) -> int:
    """Load ``DIR/design.py`` (a study script of the case directory) and run its ``main``."""
    import importlib.util

    if args.dir is None:
        d = bundled_study()
        if d is None:
            here = Path(__file__).resolve().parent.parent
            raise CaseError(
                "omase design",
                "DIR",
                f"no bundled study found (looked in {here / 'cases' / 'afw_like'} and "
                f"{Path.cwd() / 'cases' / 'afw_like'}); "
                "give the case directory",
            )
    else:
        d = Path(args.dir)
    script = d / "design.py"
    if not script.is_file():
        raise CaseError(str(d), "design.py", "missing: the directory holds no design study")
    _workers_option(args.jobs, "--jobs")
    spec = importlib.util.spec_from_file_location(f"omase_design_{d.resolve().name}", script)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # worker processes find the study's functions by module name
    spec.loader.exec_module(mod)
    argv = ["--jobs", str(args.jobs)] + (["--quick"] if args.quick else []) + (["--out", args.out] if args.out else [])
    argv += ["--force"] if args.force else []
    argv += ["--no-verify"] if args.no_verify else []
    argv += ["--quiet"] if args.quiet else []
    return int(mod.main(argv) or 0)


def cmd_analyse(args) -> int:
    """Clearance summary: flutter and flutter margin, gain and phase margins against requirements, verified."""
    from .analysis import REQUIREMENTS, clearance, model_of, require
    from .fits import stored_fit_path
    from .outputs import case_files, folder, write_atomic_text
    from .plots import damping_frequency, root_locus

    case = _load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    q_d = case.q_design if args.q_design is None else require(case, args.q_design, "q_design", "--q-design")
    _float_option(args.max_omega, "--max-omega")
    if args.report:
        rep = folder(args.report, "--report")
        stem = case.path.stem
        protected = {Path(p).resolve() for p in case_files(case) + [stored_fit_path(case)]}
        for name in (f"{stem}.md", f"{stem}-rootlocus.png", f"{stem}-damping.png"):
            if (rep / name).resolve() in protected:
                raise CaseError("--report", "", f"{rep / name} is an input of this command; write the report elsewhere")
    model = model_of(case, _eprint)
    u = UNITS[case.units]
    prog = _Progress("flutter sweep")
    try:
        cl = clearance(case, model, q_max, q_d, not args.no_verify, progress=prog)
    finally:
        prog.close()
    fr, mr, v = cl.flutter, cl.margins, cl.verification
    _warn_verification(v, case, model, q_max=q_max, q_design=q_d)
    lines = [
        f"# {case.name}",
        "",
        f"Case `{case.path.name}`: {case.n} structural modes, {case.nc} control surface{'s' if case.nc != 1 else ''}, "
        f"{model.rfa.n_states} aerodynamic states ({model.rfa.method}), {fr.pencil.N} states in all; "
        f"V = {case.V:g} {u['V']}, q swept to {q_max:g} {u['q']}.",
        "",
    ]
    ex = v.checked
    rows: list[tuple] = [("", "state space", "exact (tabulated Q)", "difference") if ex else ("", "state space")]

    def row(name, a, b, unit):
        sa = "none below q_max" if a is None else f"{a:.6g} {unit}".strip()
        if not ex:
            return (name, sa)
        sb = "none below q_max" if b is None else f"{b:.6g} {unit}".strip()
        return (name, sa, sb, _diff(a, b))

    rows.append(row("q_f", fr.q_f, v.q_f_exact, u["q"]))
    rows.append(row("omega_f", fr.omega_f, v.omega_f_exact, "rad/s"))
    rows.append(("k_f", _fmt(fr.k_f, ".4f")))
    rows.append(row("divergence_q", fr.divergence_q, v.divergence_q_exact, u["q"]))
    inst = row("lowest instability", cl.q_inst, cl.q_inst_exact, u["q"])
    kinds = [cl.kind, cl.kind_exact][: len(inst) - 1]
    rows.append((inst[0], *(f"{t} ({k})" if k else t for t, k in zip(inst[1:], kinds)), *inst[1 + len(kinds) :]))
    if q_d is not None:
        req = REQUIREMENTS["FM"]
        if cl.fm_lower_bound:
            fm = f"> {cl.fm:.3f} (no instability below q_max)"
        else:
            fm = f"{cl.fm:.3f}" if cl.fm is not None else "-"
        ok = cl.fm is not None and cl.fm >= req and not (cl.fm_lower_bound and q_max < (1 + req) * q_d)
        rows.append(
            ("flutter margin FM", f"{fm} at q_d = {q_d:g} {u['q']} (required >= {req}: {'ok' if ok else 'NOT shown'})")
        )
    rows.append(("verification", _verified_line(v, "flutter")))
    print(f"{case.name}")
    print(_table(rows))
    lines += ["| quantity | " + " | ".join(rows[0][1:]) + " |", "|---" * len(rows[0]) + "|"]
    ncol = len(rows[0])
    lines += [f"| {r[0]} | " + " | ".join(list(r[1:]) + [""] * (ncol - len(r))) + " |" for r in rows[1:]] + [""]
    if mr is not None:
        reqtxt = f"required |GM| >= {REQUIREMENTS['GM']:g} dB, |PM| >= {REQUIREMENTS['PM']:g} deg"
        print(f"  margins at q_d = {q_d:g} {u['q']} ({reqtxt}; [exact] beside each):")
        if not mr.stable:
            print("    the nominal closed loop is UNSTABLE at q_d: margins are not defined")
        lines += [
            f"Margins at q_d = {q_d:g} {u['q']} (loop broken at one gain, the others closed; exact broken-loop "
            "value of the tabulated Q(ik) in brackets):",
            "",
            "| loop | gain | GM+ [dB] | GM- [dB] | PM+ [deg] | PM- [deg] |",
            "|---|---|---|---|---|---|",
        ]
        by = {(x["actuator"], x["sensor"]): x for x in v.loops} if ex else {}
        for lp in mr.loops:
            cells = _margin_cells(lp, by.get((lp.actuator, lp.sensor)), REQUIREMENTS)
            print(
                f"    {lp.actuator} <- {lp.sensor} (G = {lp.gain:g}): "
                f"GM+ {cells[0]}, GM- {cells[1]}, PM+ {cells[2]}, PM- {cells[3]}"
            )
            lines.append(f"| {lp.actuator} <- {lp.sensor} | {lp.gain:g} | " + " | ".join(cells) + " |")
        lines.append("")
    if cl.has_verdict:
        if cl.cleared:
            verdict = "CLEARED: every requirement (FM >= 0.44, |GM| >= 6 dB, |PM| >= 60 deg) is met and verified"
        else:
            verdict = "NOT cleared: " + "; ".join(cl.reasons)
        print(f"  {verdict}")
        lines += [verdict, ""]
    if args.report:
        stem = case.path.stem
        root_locus(
            fr,
            rep / f"{stem}-rootlocus.png",
            title=f"{case.name}: root loci over q",
            q_unit=u["q"],
            max_omega=args.max_omega,
        )
        damping_frequency(
            fr, rep / f"{stem}-damping.png", title=f"{case.name}: damping and frequency versus q", q_unit=u["q"]
        )
        lines += [
            f"![root loci]({stem}-rootlocus.png)",
            "",
            f"![damping and frequency versus q]({stem}-damping.png)",
            "",
            f"Written by `omase analyse {args.case} --report {args.report}`.",
            "",
        ]
        write_atomic_text(rep / f"{stem}.md", "\n".join(lines))
        print(f"  report: {rep / (stem + '.md')}")
    return 0 if (not cl.has_verdict or cl.cleared) else EXIT_NOT_CLEARED


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="omase",
        description="Aeroservoelastic flutter, stability margins and their analytic sensitivities (Karpel's "
        "state-space method), every answer checked against the exact frequency-domain solution.",
        epilog="Exit status: 0 done; 1 numerical failure; 2 bad input; 3 a clearance not met or not verified.",
    )
    p.add_argument("--version", action="version", version=f"omase {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    case_help = "case file (omase-case/1 YAML; its NPZ files and stored fit beside it)"
    qmax_help = (
        "top of the dynamic-pressure range searched [the case's q unit: Pa (SI) or psi (in-lb-s)]; "
        "default: analysis.q_max"
    )
    qd_help = "design dynamic pressure q_d [Pa or psi]; default: analysis.q_design"
    json_help = "print one JSON object (the docs/conventions.md contract) instead of the table"
    nv_help = "skip the exact frequency-domain check of the state-space answer (default: check it)"

    an = sub.add_parser(
        "analyse",
        aliases=["analyze"],
        help="clearance: flutter margin, gain and phase margins against the requirements, verified",
        description="Flutter to q_max, the flutter margin at q_d and the gain and phase margins of every loop "
        "against FM >= 0.44, |GM| >= 6 dB, |PM| >= 60 deg; cleared only on a verified answer (exit 3 otherwise).",
    )
    an.add_argument("case", help=case_help)
    an.add_argument("--q-max", type=float, help=qmax_help)
    an.add_argument("--q-design", type=float, help=qd_help)
    an.add_argument(
        "--report", help="folder for a markdown summary, root loci and damping/frequency pictures (default: none)"
    )
    an.add_argument(
        "--max-omega", type=float, help="upper limit of the root-locus frequency axis [rad/s]; default: all roots"
    )
    an.add_argument("--no-verify", action="store_true", help=nv_help)
    an.set_defaults(func=cmd_analyse)

    nx = sub.add_parser(
        "import-nastran",
        help="import a NASTRAN SOL 145 run (deck, QHH in OP4, f06) as a case, with a verified fit",
        description="Read the deck (MKAERO, AERO, SDAMP/TABDMP1), QHH (OP4) and the f06 eigenvalues at one Mach "
        "number, write the case and fit it automatically (verified against the exact solution of the QHH).",
    )
    nx.add_argument("deck", help="NASTRAN bulk data deck (.bdf)")
    nx.add_argument("--op4", required=True, help="QHH matrices (ASCII or binary OP4)")
    nx.add_argument("--f06", required=True, help="f06 with the real eigenvalue table")
    nx.add_argument("--mach", type=float, required=True, help="Mach number to import (one of the MKAERO Machs)")
    nx.add_argument("-o", "--output", required=True, help="case YAML to write (NPZ files and fit beside it)")
    nx.add_argument("--units", default="SI", choices=["SI", "in-lb-s"], help="units of the deck (default: SI)")
    nx.add_argument(
        "--velocity",
        type=float,
        help="reference airspeed [m/s or in/s] (default: the highest FLFACT velocity of the FLUTTER card at this Mach)",
    )
    nx.add_argument(
        "--n-lags", type=int, help="manual fit: minimum-state lag roots (default: the automatic fit chooses)"
    )
    nx.add_argument(
        "--k-max", type=float, help="manual fit: fit the tables up to this reduced frequency (default: automatic)"
    )
    nx.add_argument(
        "--exact-k", type=float, nargs="*", help="manual fit: tabulated k where the fit is exact (besides 0)"
    )
    nx.set_defaults(func=cmd_import_nastran)

    f = sub.add_parser(
        "flutter",
        help="flutter dynamic pressure, frequency and every crossing, verified",
        description="Lowest flutter crossing at the case's V (or the matched point at --density), divergence and "
        "every crossing below q_max, beside the exact frequency-domain answer.",
    )
    f.add_argument("case", help=case_help)
    f.add_argument("--q-max", type=float, help=qmax_help)
    f.add_argument(
        "--density",
        type=float,
        help="matched point at this air density [kg/m^3 (SI) or lb-s^2/in^4]: the airspeed V_f of flutter; "
        "default: fixed V",
    )
    f.add_argument("--json", action="store_true", help=json_help)
    f.add_argument("--no-verify", action="store_true", help=nv_help)
    f.set_defaults(func=cmd_flutter)

    m = sub.add_parser(
        "margins",
        help="gain and phase margins of every nonzero gain at q_design, verified",
        description="Positive and negative gain margins [dB] and phase margins [deg] of every nonzero gain, the loop "
        "broken at that gain (Eq. 11-12), beside the exact broken-loop margins.",
    )
    m.add_argument("case", help=case_help)
    m.add_argument("--q-design", type=float, help=qd_help)
    m.add_argument("--json", action="store_true", help=json_help)
    m.add_argument("--no-verify", action="store_true", help=nv_help)
    m.add_argument(
        "--disk",
        action="store_true",
        help="also the disk margins: each loop broken at its actuator command and all loops at once (default: off)",
    )
    m.add_argument(
        "--skew",
        type=float,
        default=0.0,
        help="skew sigma of the disk margins, between -1 and 1 (default 0: balanced; > 0 favours gain increase)",
    )
    m.set_defaults(func=cmd_margins)

    s = sub.add_parser(
        "sensitivities",
        help="analytic derivatives of q_f, omega_f and the margins",
        description="Derivatives of q_f, omega_f and every margin with respect to gains, actuators, structure and "
        "sensor locations from one eigen-solution per critical point (Eq. 18-19, 31-39).",
    )
    s.add_argument("case", help=case_help)
    s.add_argument("--q-max", type=float, help=qmax_help)
    s.add_argument("--q-design", type=float, help=qd_help + " (margins are differentiated when given)")
    s.add_argument("--json", action="store_true", help=json_help)
    s.add_argument("--no-verify", action="store_true", help=nv_help)
    s.set_defaults(func=cmd_sensitivities)

    r = sub.add_parser(
        "fit",
        help="fit, verify and store the rational approximation; error table and picture",
        description="The automatic minimum-state fit (default): k range from the model, exact at k = 0, rigid-body "
        "slopes exact, weighted at the critical reduced frequencies, lags raised until the state-space answers "
        "agree with the exact ones. Exit 3 when no fit within max_lags meets the tolerance.",
    )
    r.add_argument("case", help=case_help)
    r.add_argument("--png", help="picture of tabulated vs fitted terms (default: <fit>.png beside the stored fit)")
    mode = r.add_mutually_exclusive_group()
    mode.add_argument("--auto", action="store_true", help="the automatic fit even if the case fixes its settings")
    mode.add_argument("--manual", action="store_true", help="the case's own settings (lags, k_max, exact_k) as given")
    r.add_argument("--json", action="store_true", help=json_help)
    r.set_defaults(func=cmd_fit)

    rl = sub.add_parser("rootlocus", help="picture of the closed-loop root loci over q (and damping/frequency)")
    rl.add_argument("case", help=case_help)
    rl.add_argument("--q-max", type=float, help=qmax_help)
    rl.add_argument("-o", "--output", help="PNG file (default: <case>-rootlocus.png beside the case)")
    rl.add_argument("--vg", help="also write damping and frequency versus q (or V) to this PNG (default: none)")
    rl.add_argument("--n-q", type=int, default=121, help="initial sweep points, refined adaptively (default: 121)")
    rl.add_argument("--max-omega", type=float, help="upper limit of the frequency axis [rad/s]; default: all roots")
    rl.add_argument(
        "--density", type=float, help="matched-point sweep over V at this density (V-g plot); default: fixed V"
    )
    rl.set_defaults(func=cmd_rootlocus)

    sw = sub.add_parser(
        "sweep",
        help="flutter clearance and margins over many conditions (serial, process pool, dask), verified",
        description="Every case x q_design x gain set of an omase-sweep/1 spec; one table row per condition, written "
        "as it completes; exit 3 when a condition fails or is not cleared.",
    )
    sw.add_argument("spec", help="sweep spec (omase-sweep/1 YAML)")
    sw.add_argument("--executor", choices=["serial", "process", "dask"], help="override the spec's executor")
    sw.add_argument(
        "--workers", type=int, help="override the spec's worker count (default: the spec's, else the cores)"
    )
    sw.add_argument("--scheduler", help="dask scheduler address (default: a LocalCluster)")
    sw.add_argument(
        "--resume", action="store_true", help="keep the rows of the existing table and run only the missing conditions"
    )
    sw.add_argument("--json", action="store_true", help="print the rows as JSON")
    sw.add_argument("--no-verify", action="store_true", help=nv_help)
    sw.set_defaults(func=cmd_sweep)

    bn = sub.add_parser(
        "bench", help="benchmarks: eigen-solutions per flutter point, gradients vs FD, model size, verification cost"
    )
    bn.add_argument("--quick", action="store_true", help="smaller N and model sizes, design --quick (about 2 min)")
    bn.add_argument("--json", action="store_true", help="print the JSON result")
    bn.add_argument("--report", help="write the markdown report here (default: reports/benchmarks.md for a full run)")
    bn.add_argument("--root", default=".", help="the omase checkout (cases/ and reports/); default: the current folder")
    bn.set_defaults(func=cmd_bench)

    ds = sub.add_parser(
        "design",
        help="run a case directory's design study end to end (its design.py) and write its report",
        description="Runs every study of DIR/design.py (default: the bundled AFW-like wing, cases/afw_like beside the "
        "installed omase) in parallel, verifies every final design and writes the report folder.",
    )
    ds.add_argument(
        "dir", nargs="?", default=None, help="case directory with a design.py (default: the bundled cases/afw_like)"
    )
    ds.add_argument(
        "--quick",
        action="store_true",
        help="a few iterations per optimisation (a smoke test; not the report's numbers)",
    )
    ds.add_argument("--jobs", type=int, default=2, help="worker processes (default: 2)")
    ds.add_argument("--out", help="report directory (default: the study's own, reports/<case>)")
    ds.add_argument("--force", action="store_true", help="write into a non-empty folder omase did not write")
    ds.add_argument("--no-verify", action="store_true", help="skip the exact check of the final designs")
    ds.add_argument(
        "--quiet", action="store_true", help="no line per optimiser evaluation and verification round (default: shown)"
    )
    ds.set_defaults(func=cmd_design)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``omase`` console script."""
    from threadpoolctl import threadpool_limits

    from .stability.eigen import blas_thread_count

    args = build_parser().parse_args(argv)
    stdout = sys.stdout
    sys.stdout = _ReaderMayLeave(stdout)
    try:
        # Small dense eigenproblems: one BLAS thread is fastest and repeatable (docs/libraries.md).
        with threadpool_limits(limits=blas_thread_count(), user_api="blas"):
            return int(args.func(args) or 0)
    except CaseError as exc:
        _eprint(f"omase: error: {exc}")
        return 2
    except ConvergenceError as exc:
        _eprint(f"omase: numerical failure: {exc}")
        return 1
    except KeyboardInterrupt:
        _eprint("omase: interrupted")
        return 130
    except BrokenPipeError:  # a closed pipe that did not pass through stdout: the verdict is unknown, never 'done'
        return 1
    except Exception as exc:  # a bug: one line unless asked for the traceback
        if os.environ.get("OMASE_DEBUG"):
            raise
        _eprint(f"omase: internal error: {type(exc).__name__}: {exc} (set OMASE_DEBUG=1 for the traceback)")
        return 1
    finally:
        if sys.stdout.left:  # the reader closed the pipe: nothing more to show; at exit Python must not flush there
            try:
                os.dup2(os.open(os.devnull, os.O_WRONLY), stdout.fileno())
            except (OSError, ValueError):
                pass
        sys.stdout = stdout


class _ReaderMayLeave:
    """stdout that a reader may close (``omase analyse case.yaml | head -1``): the rest of the output is dropped and
    the command runs to its end, so the exit status is still the verdict (3 stays 3), never 'done'."""

    def __init__(self, stream):
        self._stream = stream
        self.left = False

    def write(self, text: str) -> int:
        if not self.left:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self.left = True
        return len(text)

    def flush(self) -> None:
        if not self.left:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self.left = True

    def __getattr__(self, name):
        return getattr(self._stream, name)


if __name__ == "__main__":
    raise SystemExit(main())
