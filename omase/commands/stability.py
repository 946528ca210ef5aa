"""`omase flutter`, `omase margins`, `omase sensitivities` and `omase rootlocus`: the stability questions of a case."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import CaseError
from .common import (
    UNITS,
    Progress,
    density_option,
    diff,
    eprint,
    float_option,
    fmt,
    load,
    table,
    verified_line,
    warn_verification,
)


def cmd_flutter(args) -> int:
    from ..analysis import checked, flutter_of, model_of, require, unstable_at_start_json

    case = load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    density = density_option(args.density, case)
    model = model_of(case, eprint)
    prog = Progress("flutter sweep")
    try:
        res = flutter_of(model, q_max, density, progress=prog)
    finally:
        prog.close()
    v = checked(case, model, res, None, not args.no_verify)
    js = res.to_json() | {"unstable_at_start": unstable_at_start_json(res), "verification": v.to_json()}
    warn_verification(v, case, model, density=density, q_max=q_max)
    if args.json:
        print(json.dumps(js))
        return 0
    u = UNITS[case.units]
    print(
        f"{case.name}: flutter, q in (0, {q_max:g}] {u['q']}"
        + (f", matched point at density {density:g} {u['rho']}" if density else f", V = {res.V:g} {u['V']}")
    )
    from ..verification import start_roots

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
        a = f"{fmt(ss, spec)} {unit}".strip() if ss is not None else "none"
        if not v.checked:
            return (name, a)
        b = f"{fmt(ex, spec)} {unit}".strip() if ex is not None else "none"
        return (name, a, b, diff(ss, ex, rel))

    if density is not None:
        rows.append(row("V_f", res.V_f, v.V_f_exact, u["V"]))
    rows.append(row("q_f", res.q_f, v.q_f_exact, u["q"]))
    rows.append(row("omega_f", res.omega_f, v.omega_f_exact, "rad/s"))
    hz = res.omega_f / (2 * math.pi) if res.omega_f else None
    rows.append(("f_f", f"{fmt(hz, '.4g')} Hz" if hz else "-"))
    rows.append(("k_f", fmt(res.k_f, ".4f")))
    rows.append(("mode", "-" if res.mode is None else (model.modes[res.mode] if model.modes else str(res.mode))))
    rows.append(row("divergence_q", res.divergence_q, v.divergence_q_exact if v.checked else None, u["q"]))
    rows.append(("verification", verified_line(v, "flutter")))
    for lam0, rigid, k in start_roots(res, k_max):
        what = "rigid-body (flight-mechanics) root" if rigid else "root"
        beyond = f" (k = {k:.3g} beyond the tabulated k <= {k_max:g}: the fit's extrapolation)" if k > k_max else ""
        rows.append(
            ("note", f"{what} {lam0.real:.4g}{lam0.imag:+.4g}i 1/s unstable at the smallest q analysed{beyond}")
        )
    print(table(rows))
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


def margin_cells(lp, ex: dict | None, requirements: dict | None = None) -> list[str]:
    """The four margins of a loop, each with its exact value [in brackets] when checked. Without
    ``requirements``: value and frequency in separate cells (the margins table); with them: one cell each,
    ``value at omega rad/s``, marked ``(low)`` below the requirement (the clearance summary)."""
    cells = []
    for key, unit, req in MARGINS:
        m = getattr(lp, key)
        spec = ".3f" if unit == "db" and requirements is None else ".2f"
        if requirements is None:
            cell = fmt(m.value, spec)
        else:
            low = m.value is not None and abs(m.value) < requirements[req]
            cell = "none" if m.value is None else f"{m.value:.2f} at {m.omega:.4g} rad/s" + (" (low)" if low else "")
        if ex is not None:
            e = ex.get(f"{key}_{unit}_exact")
            cell += f" [{fmt(e, spec) if requirements is None else ('none' if e is None else format(e, '.2f'))}]"
        cells += [cell, fmt(m.omega, ".5g")] if requirements is None else [cell]
    return cells


def cmd_margins(args) -> int:
    from ..analysis import checked, model_of, require
    from ..stability.margins import margins

    case = load(args.case)
    q_d = require(case, args.q_design, "q_design", "--q-design")
    if not case.actuators:
        raise CaseError(case.file, "control", "missing: an open-loop case has no loops to take margins of")
    model = model_of(case, eprint)
    res = margins(model, q_d)
    fr = None
    if not args.no_verify:
        from ..stability.flutter import flutter

        # The exact nominal stability at q_d comes from the flutter crossings below it.
        fr = flutter(model, max(q_d * 1.5, case.q_max or 0.0))
    v = checked(case, model, fr, res, not args.no_verify)
    dres, ditems = None, []
    if args.disk:
        from ..stability.disk import check_skew, disk_analysis
        from ..verification import check_disk

        dres = disk_analysis(model, q_d, sigma=check_skew(args.skew, "--skew"))
        if v.checked:
            ditems, dprob = check_disk(model, dres, v.tolerance)
            v.problems += dprob
            v.ok = v.ok and not dprob
    warn_verification(v, case, model, q_design=q_d)
    if args.json:
        js = res.to_json() | {"verification": v.to_json()}
        if dres is not None:
            js["disk"] = disk_json(dres, model, ditems)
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
        c = margin_cells(lp, by.get((lp.actuator, lp.sensor)) if v.checked else None)
        print(
            f"  {lp.actuator + ' <- ' + lp.sensor:<24} {lp.gain:>10.4g} {c[0]:>18} {c[1]:>9} {c[2]:>18} "
            f"{c[3]:>9} {c[4]:>18} {c[5]:>9} {c[6]:>18} {c[7]:>9}"
        )
    print("  '-': no crossing in the searched range (gain 0.01x..100x, phase +-180 deg)")
    print("  [exact]: the broken-loop margin of the tabulated Q(ik)" if v.checked else f"  {v.reason}")
    if dres is not None:
        print_disk(dres, model, ditems, u)
    if not res.stable and v.checked and v.ok:
        print("  verification: ok: the exact solution has the closed loop unstable at q_d too")
    else:
        print(f"  verification: {verified_line(v, 'margins')}")
    return 0


def disk_json(dres, model, items: list[dict]) -> dict:
    """The ``disk`` object with the exact disk sizes beside each (``alpha_exact``, null when not checked)."""
    js = dres.to_json(model)
    ex = {x["loop"]: x for x in items}
    for lp in js["loops"]:
        lp["alpha_exact"] = ex.get(f"loop {lp['actuator']}", {}).get("alpha_exact")
    if js["multiloop"] is not None:
        js["multiloop"]["alpha_exact"] = ex.get("all loops at once", {}).get("alpha_exact")
    return js


def print_disk(dres, model, items: list[dict], u: dict) -> None:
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
    from ..analysis import checked, model_of, require, sensitivity_results

    case = load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    q_d = args.q_design if args.q_design is not None else case.q_design
    if q_d is not None:
        q_d = require(case, args.q_design, "q_design", "--q-design")
    model = model_of(case, eprint)
    out, fr, mr = sensitivity_results(model, q_max, q_d)
    v = checked(case, model, fr, mr, not args.no_verify)
    out["verification"] = v.to_json()
    warn_verification(v, case, model, q_max=q_max, q_design=q_d)
    if args.json:
        print(json.dumps(out))
        return 0
    u = UNITS[case.units]
    print(f"{case.name}: analytic sensitivities (Eq. 18-19, 31-39) of the state-space model")
    print(
        f"  q_f = {fmt(out['q_f'])} {u['q']}, omega_f = {fmt(out['omega_f'])} rad/s"
        + (f", margins at q_d = {q_d:g} {u['q']}" if q_d else "")
    )
    print(f"  verification of the point they are taken at: {verified_line(v, 'flutter')}")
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


def cmd_rootlocus(args) -> int:
    from ..analysis import model_of, require
    from ..fits import stored_fit_path
    from ..outputs import case_files, target
    from ..plots import damping_frequency, root_locus
    from ..stability.flutter import flutter, matched_flutter

    case = load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    density = density_option(args.density, case)
    float_option(args.max_omega, "--max-omega")
    if not 2 <= args.n_q <= 10000:
        raise CaseError("--n-q", "", f"expected 2 .. 10000 sweep points, got {args.n_q}")
    protected = case_files(case) + [stored_fit_path(case)]
    out = Path(args.output) if args.output else Path(case.directory) / f"{case.path.stem}-rootlocus.png"
    target(out, "-o", protected)
    if args.vg:
        target(args.vg, "--vg", protected + [out])
    model = model_of(case, eprint)
    prog = Progress("root-locus sweep")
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
