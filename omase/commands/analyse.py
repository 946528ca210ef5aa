"""`omase analyse`: every question of a case at once, with a report."""

from __future__ import annotations

from pathlib import Path

from ..errors import CaseError
from .common import (
    EXIT_NOT_CLEARED,
    UNITS,
    Progress,
    diff,
    eprint,
    float_option,
    fmt,
    load,
    table,
    verified_line,
    warn_verification,
)
from .stability import margin_cells


def cmd_analyse(args) -> int:
    """Clearance summary: flutter and flutter margin, gain and phase margins against requirements, verified."""
    from ..analysis import clearance, model_of, require

    case = load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    q_d = case.q_design if args.q_design is None else require(case, args.q_design, "q_design", "--q-design")
    float_option(args.max_omega, "--max-omega")
    rep = _report_folder(args.report, case) if args.report else None
    model = model_of(case, eprint)
    u = UNITS[case.units]
    prog = Progress("flutter sweep")
    try:
        cl = clearance(case, model, q_max, q_d, not args.no_verify, progress=prog)
    finally:
        prog.close()
    fr, mr, v = cl.flutter, cl.margins, cl.verification
    warn_verification(v, case, model, q_max=q_max, q_design=q_d)
    lines = [
        f"# {case.name}",
        "",
        f"Case `{case.path.name}`: {case.n} structural modes, {case.nc} control surface{'s' if case.nc != 1 else ''}, "
        f"{model.rfa.n_states} aerodynamic states ({model.rfa.method}), {fr.pencil.N} states in all; "
        f"V = {case.V:g} {u['V']}, q swept to {q_max:g} {u['q']}.",
        "",
    ]
    rows = _flutter_rows(cl, q_max, q_d, u)
    print(f"{case.name}")
    print(table(rows))
    lines += ["| quantity | " + " | ".join(rows[0][1:]) + " |", "|---" * len(rows[0]) + "|"]
    ncol = len(rows[0])
    lines += [f"| {r[0]} | " + " | ".join(list(r[1:]) + [""] * (ncol - len(r))) + " |" for r in rows[1:]] + [""]
    if mr is not None:
        lines += _margin_lines(cl, q_d, u)
    if cl.has_verdict:
        if cl.cleared:
            verdict = "CLEARED: every requirement (FM >= 0.44, |GM| >= 6 dB, |PM| >= 60 deg) is met and verified"
        else:
            verdict = "NOT cleared: " + "; ".join(cl.reasons)
        print(f"  {verdict}")
        lines += [verdict, ""]
    if rep is not None:
        _write_report(args, case, fr, rep, lines, u)
    return 0 if (not cl.has_verdict or cl.cleared) else EXIT_NOT_CLEARED


def _report_folder(report: str, case) -> Path:
    """The ``--report`` folder, refused when one of the report's files would overwrite an input of the case."""
    from ..fits import stored_fit_path
    from ..outputs import case_files, folder

    rep = folder(report, "--report")
    stem = case.path.stem
    protected = {Path(p).resolve() for p in case_files(case) + [stored_fit_path(case)]}
    for name in (f"{stem}.md", f"{stem}-rootlocus.png", f"{stem}-damping.png"):
        if (rep / name).resolve() in protected:
            raise CaseError("--report", "", f"{rep / name} is an input of this command; write the report elsewhere")
    return rep


def _flutter_rows(cl, q_max: float, q_d: float | None, u: dict) -> list[tuple]:
    """The flutter table: state-space values beside the exact ones, the flutter margin and the verification."""
    from ..analysis import REQUIREMENTS

    fr, v = cl.flutter, cl.verification
    ex = v.checked
    rows: list[tuple] = [("", "state space", "exact (tabulated Q)", "difference") if ex else ("", "state space")]

    def row(name, a, b, unit):
        sa = "none below q_max" if a is None else f"{a:.6g} {unit}".strip()
        if not ex:
            return (name, sa)
        sb = "none below q_max" if b is None else f"{b:.6g} {unit}".strip()
        return (name, sa, sb, diff(a, b))

    rows.append(row("q_f", fr.q_f, v.q_f_exact, u["q"]))
    rows.append(row("omega_f", fr.omega_f, v.omega_f_exact, "rad/s"))
    rows.append(("k_f", fmt(fr.k_f, ".4f")))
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
    rows.append(("verification", verified_line(v, "flutter")))
    return rows


def _margin_lines(cl, q_d: float, u: dict) -> list[str]:
    """The margins of every loop, printed and as the report's table (exact values in brackets)."""
    from ..analysis import REQUIREMENTS

    mr, v = cl.margins, cl.verification
    reqtxt = f"required |GM| >= {REQUIREMENTS['GM']:g} dB, |PM| >= {REQUIREMENTS['PM']:g} deg"
    print(f"  margins at q_d = {q_d:g} {u['q']} ({reqtxt}; [exact] beside each):")
    if not mr.stable:
        print("    the nominal closed loop is UNSTABLE at q_d: margins are not defined")
    lines = [
        f"Margins at q_d = {q_d:g} {u['q']} (loop broken at one gain, the others closed; exact broken-loop "
        "value of the tabulated Q(ik) in brackets):",
        "",
        "| loop | gain | GM+ [dB] | GM- [dB] | PM+ [deg] | PM- [deg] |",
        "|---|---|---|---|---|---|",
    ]
    by = {(x["actuator"], x["sensor"]): x for x in v.loops} if v.checked else {}
    for lp in mr.loops:
        cells = margin_cells(lp, by.get((lp.actuator, lp.sensor)), REQUIREMENTS)
        print(
            f"    {lp.actuator} <- {lp.sensor} (G = {lp.gain:g}): "
            f"GM+ {cells[0]}, GM- {cells[1]}, PM+ {cells[2]}, PM- {cells[3]}"
        )
        lines.append(f"| {lp.actuator} <- {lp.sensor} | {lp.gain:g} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _write_report(args, case, fr, rep: Path, lines: list[str], u: dict) -> None:
    """The markdown summary with the root loci and the damping/frequency pictures."""
    from ..outputs import write_atomic_text
    from ..plots import damping_frequency, root_locus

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
    lines = [
        *lines,
        f"![root loci]({stem}-rootlocus.png)",
        "",
        f"![damping and frequency versus q]({stem}-damping.png)",
        "",
        f"Written by `omase analyse {args.case} --report {args.report}`.",
        "",
    ]
    write_atomic_text(rep / f"{stem}.md", "\n".join(lines))
    print(f"  report: {rep / (stem + '.md')}")
