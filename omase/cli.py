"""Command line: ``omase analyse | flutter | margins | sensitivities | fit | rootlocus`` (CONVENTIONS.md).

Human output is an aligned table with units; ``--json`` prints exactly the contract. Exit status
0 on success, 2 on bad input (one line naming the file and field), 1 on a numerical failure.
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

UNITS = {
    "SI": {"q": "Pa", "V": "m/s", "rho": "kg/m^3"},
    "in-lb-s": {"q": "psi", "V": "in/s", "rho": "lb-s^2/in^4"},
}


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


def _table(rows: list[tuple[str, str]]) -> str:
    w = max(len(r[0]) for r in rows)
    return "\n".join(f"  {k:<{w}}  {v}" for k, v in rows)


def _load(path: str):
    from .case import load_case

    return load_case(path)


def cmd_flutter(args) -> int:
    from .analysis import flutter_of, model_of, require

    case = _load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    if args.density is not None and not (args.density > 0 and math.isfinite(args.density)):
        raise CaseError("--density", "", f"must be positive and finite, got {args.density}")
    model = model_of(case, _eprint)
    prog = _Progress("flutter sweep")
    try:
        res = flutter_of(model, q_max, args.density, progress=prog)
    finally:
        prog.close()
    js = res.to_json()
    if args.json:
        print(json.dumps(js))
        return 0
    u = UNITS[case.units]
    print(
        f"{case.name}: flutter, q in (0, {q_max:g}] {u['q']}"
        + (f", matched point at density {args.density:g} {u['rho']}" if args.density else f", V = {res.V:g} {u['V']}")
    )
    if res.q_f is None:
        print("  no flutter below q_max")
    rows = [
        ("q_f", f"{_fmt(res.q_f)} {u['q']}" if res.q_f is not None else "none below q_max"),
        (
            "omega_f",
            f"{_fmt(res.omega_f)} rad/s ({_fmt(res.omega_f / (2 * math.pi) if res.omega_f else None, '.4g')} Hz)",
        ),
        ("k_f", _fmt(res.k_f, ".4f")),
        (
            "mode",
            _fmt(res.mode, "d") if res.mode is None else (model.modes[res.mode] if model.modes else str(res.mode)),
        ),
        ("divergence_q", f"{_fmt(res.divergence_q)} {u['q']}" if res.divergence_q else "none below q_max"),
    ]
    if args.density is not None:
        rows.insert(0, ("V_f", f"{_fmt(res.V_f)} {u['V']}"))
    for lam0, rigid in res.unstable_roots_at_start:
        what = "rigid-body (flight-mechanics) root" if rigid else "root"
        rows.append(
            (
                "note",
                f"{what} {lam0.real:.4g}{lam0.imag:+.4g}i 1/s unstable already at the smallest q "
                "analysed: no crossing, so not flutter",
            )
        )
    print(_table(rows))
    if res.crossings:
        print("  crossings:")
        print(f"    {'q [' + u['q'] + ']':>14}  {'omega [rad/s]':>14}  direction")
        for c in res.crossings:
            print(f"    {c.t:14.6g}  {c.omega:14.6g}  {c.direction}")
    return 0


def cmd_margins(args) -> int:
    from .analysis import model_of, require
    from .stability.margins import margins

    case = _load(args.case)
    q_d = require(case, args.q_design, "q_design", "--q-design")
    if not case.actuators:
        raise CaseError(case.file, "control", "missing: an open-loop case has no loops to take margins of")
    model = model_of(case, _eprint)
    res = margins(model, q_d)
    if args.json:
        print(json.dumps(res.to_json()))
        return 0
    u = UNITS[case.units]
    print(f"{case.name}: stability margins at q_d = {q_d:g} {u['q']} (loop broken at one gain, others closed)")
    if not res.stable:
        print("  the nominal closed loop is UNSTABLE at q_d: margins are not defined")
    hdr = (
        f"  {'loop':<24} {'gain':>10} {'GM+ [dB]':>9} {'at rad/s':>9} {'GM- [dB]':>9} {'at rad/s':>9} "
        f"{'PM+ [deg]':>10} {'at rad/s':>9} {'PM- [deg]':>10} {'at rad/s':>9}"
    )
    print(hdr)
    for lp in res.loops:
        cells = []
        for key, spec in (("gm_pos", ".3f"), ("gm_neg", ".3f"), ("pm_pos", ".2f"), ("pm_neg", ".2f")):
            m = getattr(lp, key)
            cells += [_fmt(m.value, spec), _fmt(m.omega, ".5g")]
        print(
            f"  {lp.actuator + ' <- ' + lp.sensor:<24} {lp.gain:>10.4g} {cells[0]:>9} {cells[1]:>9} {cells[2]:>9} "
            f"{cells[3]:>9} {cells[4]:>10} {cells[5]:>9} {cells[6]:>10} {cells[7]:>9}"
        )
    print("  '-': no crossing in the searched range (gain 0.01x..100x, phase +-180 deg)")
    return 0


def cmd_sensitivities(args) -> int:
    from .analysis import model_of, require, sensitivities

    case = _load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    q_d = args.q_design if args.q_design is not None else case.q_design
    if q_d is not None:
        q_d = require(case, q_d, "q_design", "--q-design")
    model = model_of(case, _eprint)
    out = sensitivities(model, q_max, q_d)
    if args.json:
        print(json.dumps(out))
        return 0
    u = UNITS[case.units]
    print(f"{case.name}: analytic sensitivities (Eq. 18-19, 31-39)")
    print(
        f"  q_f = {_fmt(out['q_f'])} {u['q']}, omega_f = {_fmt(out['omega_f'])} rad/s"
        + (f", margins at q_d = {q_d:g} {u['q']}" if q_d else "")
    )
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

    from .plots import rfa_fit
    from .rfa import fit_case, save_fit

    case = _load(args.case)
    rfa = fit_case(case)
    path = save_fit(case, rfa)
    Q = np.concatenate([case.Qs, case.Qc], axis=2)
    names = (case.modes or [f"mode {i}" for i in range(case.n)]) + list(case.surfaces)
    png = Path(args.png) if args.png else path.with_suffix(".png")
    rfa_fit(case.k, Q, rfa, png, names)
    if args.json:
        print(
            json.dumps(
                {
                    "method": rfa.method,
                    "lags": rfa.lags.tolist(),
                    "n_states": rfa.n_states,
                    "iterations": rfa.iterations,
                    "weighted_error": float(rfa.history[-1]),
                    "error": rfa.error.tolist(),
                    "fit": str(path),
                    "png": str(png),
                }
            )
        )
        return 0
    print(
        f"{case.name}: {rfa.method} fit, lags {', '.join(f'{g:.4g}' for g in rfa.lags)} "
        f"({rfa.n_states} aerodynamic states), {rfa.iterations} iterations"
    )
    print(
        f"  weighted error {rfa.history[0]:.4e} -> {rfa.history[-1]:.4e}; exact at k = 0"
        + (f" and k = {', '.join(f'{x:g}' for x in rfa.exact_k)}" if rfa.exact_k.size else "")
    )
    print("  error per term, max_k |Q~ - Q| / max_k |Q| (rows: modes, columns: modes then surfaces):")
    w = max(len(nm) for nm in names)
    print("  " + " " * w + "".join(f" {nm[:10]:>10}" for nm in names))
    for i in range(case.n):
        print("  " + f"{names[i]:<{w}}" + "".join(f" {rfa.error[i, j]:>10.3%}" for j in range(Q.shape[2])))
    print(f"  stored: {path}\n  picture: {png}")
    return 0


def cmd_rootlocus(args) -> int:
    from .analysis import model_of, require
    from .plots import damping_frequency, root_locus
    from .stability.flutter import flutter

    case = _load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    model = model_of(case, _eprint)
    prog = _Progress("root-locus sweep")
    try:
        if args.density is not None:
            from .stability.flutter import matched_flutter

            res = matched_flutter(model, args.density, q_max, n_v=args.n_q, progress=prog)
        else:
            res = flutter(model, q_max, n_q=args.n_q, progress=prog)
    finally:
        prog.close()
    u = UNITS[case.units]
    out = Path(args.output) if args.output else Path(case.directory) / f"{case.path.stem}-rootlocus.png"
    root_locus(
        res,
        out,
        title=f"{case.name}: closed-loop root loci, q up to {q_max:g} {u['q']}",
        q_unit=u["q"],
        max_omega=args.max_omega,
    )
    print(f"root loci: {out}")
    if args.vg:
        damping_frequency(res, args.vg, title=f"{case.name}: damping and frequency", q_unit=u["q"], v_unit=u["V"])
        print(f"damping/frequency: {args.vg}")
    if res.q_f is not None:
        print(f"flutter: q_f = {res.q_f:.6g} {u['q']}, omega_f = {res.omega_f:.6g} rad/s")
    else:
        print("no flutter below q_max")
    return 0


def cmd_import_nastran(args) -> int:
    """Import a SOL 145 run: QHH (OP4), generalized mass/stiffness (f06), Machs and k (deck)."""
    from .case import load_case, save_case
    from .nastran import import_nastran
    from .rfa import fit_case, save_fit

    case = import_nastran(args.deck, args.op4, args.f06, args.mach, units=args.units)
    case.rfa = {"method": "minimum-state", "n_lags": args.n_lags, "k_max": args.k_max}
    if args.exact_k:
        case.rfa["exact_k"] = list(args.exact_k)
    out = save_case(case, args.output)
    case = load_case(out)  # validate what was written
    rfa = fit_case(case)
    fit = save_fit(case, rfa)
    n_rigid = int(sum(1 for v in case.Ks.diagonal() if v == 0.0))
    print(f"{case.name}")
    print(
        _table(
            [
                ("case", str(out)),
                ("modes", f"{case.n} ({n_rigid} rigid-body)"),
                ("reduced frequencies", f"{case.k.size} ({case.k[0]:g} ... {case.k[-1]:g}), b = {case.b:g}"),
                ("structural damping", "TABDMP1 (SDAMP)" if case.has_Bs else "none (no SDAMP in the case control)"),
                ("RFA", f"{rfa.method}, {rfa.lags.size} lags, fitted for k <= {args.k_max:g}, stored in {fit.name}"),
            ]
        )
    )
    return 0


def cmd_sweep(args) -> int:
    """Run a sweep spec; one progress line per finished tenth on stderr, a summary or JSON on stdout."""
    from .sweep import load_spec, run_sweep

    spec = load_spec(args.spec)
    if args.executor:
        spec.executor = args.executor
    if args.workers is not None:
        if args.workers < 1:
            raise CaseError(args.spec, "--workers", f"must be at least 1, got {args.workers}")
        spec.workers = args.workers
    if args.scheduler:
        spec.executor, spec.scheduler = "dask", args.scheduler
    n = len(spec.tasks)
    step = max(1, n // 10)
    t0 = time.perf_counter()

    def progress(i, total):
        if i % step == 0 or i == total:
            _eprint(f"omase sweep: {i}/{total} conditions ({time.perf_counter() - t0:.1f} s)")

    _eprint(f"omase sweep: {n} conditions on {spec.executor} ({spec.workers} workers)")
    rows = run_sweep(spec, progress)
    if args.json:
        print(json.dumps({"rows": rows}, default=float))
        return 0
    bad = [r for r in rows if r["error"]]
    cleared = sum(bool(r["cleared"]) for r in rows)
    print(f"{n} conditions: {cleared} cleared, {n - cleared - len(bad)} not cleared, {len(bad)} failed")
    for r in bad:
        print(f"  FAILED {Path(r['case']).name} q_d={r['q_design']} gains={r['gains']}: {r['error']}")
    if spec.output is not None:
        print(f"table: {spec.output}")
    if spec.plot is not None:
        print(f"plot: {spec.plot}")
    return 0


def cmd_bench(args) -> int:
    """Run the benchmarks (progress on stderr); JSON or a summary on stdout; the report for full runs."""
    from .bench import report, run
    from .case import write_atomic_text

    root = Path(args.root).resolve()
    if not (root / "cases" / "afw_like" / "afw_like.yaml").is_file():
        raise CaseError(str(root), "--root", "not an omase checkout (cases/afw_like/afw_like.yaml missing)")
    t0 = time.perf_counter()
    res = run(root, args.quick, lambda msg: _eprint(f"omase bench [{time.perf_counter() - t0:5.0f} s] {msg}"))
    res["seconds"] = time.perf_counter() - t0
    path = args.report or (None if args.quick else str(root / "reports" / "benchmarks.md"))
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
        print(f"design study: {res['design_seconds']:.0f} s" + (f"; report {path}" if path else ""))
    return 0


def cmd_design(args) -> int:
    """Load ``DIR/design.py`` (a study script of the case directory) and run its ``main``."""
    import importlib.util

    script = Path(args.dir) / "design.py"
    if not script.is_file():
        raise CaseError(str(args.dir), "design.py", "missing: the directory holds no design study")
    if args.jobs < 1:
        raise CaseError(str(args.dir), "--jobs", f"must be at least 1, got {args.jobs}")
    spec = importlib.util.spec_from_file_location(f"omase_design_{Path(args.dir).resolve().name}", script)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # worker processes find the study's functions by module name
    spec.loader.exec_module(mod)
    argv = ["--jobs", str(args.jobs)] + (["--quick"] if args.quick else []) + (["--out", args.out] if args.out else [])
    return int(mod.main(argv) or 0)


def cmd_analyse(args) -> int:
    """Clearance summary: flutter and flutter margin, gain and phase margins against requirements."""
    from .analysis import REQUIREMENTS, model_of, require
    from .case import write_atomic_text
    from .plots import damping_frequency, root_locus
    from .stability.flutter import flutter
    from .stability.margins import margins

    case = _load(args.case)
    q_max = require(case, args.q_max, "q_max", "--q-max")
    q_d = case.q_design if args.q_design is None else args.q_design
    if q_d is not None:
        q_d = require(case, q_d, "q_design", "--q-design")
    model = model_of(case, _eprint)
    u = UNITS[case.units]
    prog = _Progress("flutter sweep")
    try:
        fr = flutter(model, q_max, n_q=121, progress=prog)
    finally:
        prog.close()
    lines = [
        f"# {case.name}",
        "",
        f"Case `{case.path.name}`: {case.n} structural modes, {case.nc} control surface{'s' if case.nc != 1 else ''}, "
        f"{model.rfa.n_states} aerodynamic states ({model.rfa.method}), {fr.pencil.N} states in all; "
        f"V = {case.V:g} {u['V']}, q swept to {q_max:g} {u['q']}.",
        "",
    ]
    rows = [
        ("q_f", f"{_fmt(fr.q_f)} {u['q']}" if fr.q_f is not None else f"none below {q_max:g} {u['q']}"),
        ("omega_f", f"{_fmt(fr.omega_f)} rad/s"),
        ("k_f", _fmt(fr.k_f, ".4f")),
        ("divergence_q", f"{_fmt(fr.divergence_q)} {u['q']}" if fr.divergence_q else "none below q_max"),
    ]
    verdicts = []
    if q_d is not None:
        fm = None if fr.q_f is None else (fr.q_f - q_d) / q_d  # Eq. 10
        ok = fm is None or fm >= REQUIREMENTS["FM"]
        verdicts.append(ok)
        rows.append(
            (
                "flutter margin FM",
                (f"> {(q_max - q_d) / q_d:.3f}" if fm is None else f"{fm:.3f}")
                + f" at q_d = {q_d:g} {u['q']} (required >= {REQUIREMENTS['FM']}: {'ok' if ok else 'VIOLATED'})",
            )
        )
    print(f"{case.name}")
    print(_table(rows))
    lines += ["| quantity | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows] + [""]
    if q_d is not None and case.actuators:
        mr = margins(model, q_d)
        req = f"required |GM| >= {REQUIREMENTS['GM']:g} dB, |PM| >= {REQUIREMENTS['PM']:g} deg"
        print(f"  margins at q_d = {q_d:g} {u['q']} ({req}):")
        if not mr.stable:
            print("    the nominal closed loop is UNSTABLE at q_d: margins are not defined")
            verdicts.append(False)
        lines += [
            f"Margins at q_d = {q_d:g} {u['q']} (loop broken at one gain, the others closed):",
            "",
            "| loop | gain | GM+ [dB] | GM- [dB] | PM+ [deg] | PM- [deg] |",
            "|---|---|---|---|---|---|",
        ]
        for lp in mr.loops:
            cells = []
            for key, req in (("gm_pos", "GM"), ("gm_neg", "GM"), ("pm_pos", "PM"), ("pm_neg", "PM")):
                m = getattr(lp, key)
                ok = m.value is None or abs(m.value) >= REQUIREMENTS[req]
                verdicts.append(ok)
                cells.append(
                    "none" if m.value is None else f"{m.value:.2f} at {m.omega:.4g} rad/s" + ("" if ok else " (low)")
                )
            print(
                f"    {lp.actuator} <- {lp.sensor} (G = {lp.gain:g}): "
                f"GM+ {cells[0]}, GM- {cells[1]}, PM+ {cells[2]}, PM- {cells[3]}"
            )
            lines.append(f"| {lp.actuator} <- {lp.sensor} | {lp.gain:g} | " + " | ".join(cells) + " |")
        lines.append("")
    verdict = "meets" if all(verdicts) else "does NOT meet"
    if verdicts:
        print(f"  the case {verdict} the margin requirements (FM >= 0.44, |GM| >= 6 dB, |PM| >= 60 deg)")
        lines += [f"The case {verdict} the margin requirements FM >= 0.44, |GM| >= 6 dB, |PM| >= 60 deg.", ""]
    if args.report:
        out = Path(args.report)
        stem = case.path.stem
        root_locus(
            fr,
            out / f"{stem}-rootlocus.png",
            title=f"{case.name}: root loci over q",
            q_unit=u["q"],
            max_omega=args.max_omega,
        )
        damping_frequency(
            fr, out / f"{stem}-damping.png", title=f"{case.name}: damping and frequency versus q", q_unit=u["q"]
        )
        lines += [
            f"![root loci]({stem}-rootlocus.png)",
            "",
            f"![damping and frequency versus q]({stem}-damping.png)",
            "",
            f"Written by `omase analyse {args.case} --report {args.report}`.",
            "",
        ]
        write_atomic_text(out / f"{stem}.md", "\n".join(lines))
        print(f"  report: {out / (stem + '.md')}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="omase", description="Aeroservoelastic flutter, margins and sensitivities (Karpel)."
    )
    p.add_argument("--version", action="version", version=f"omase {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    an = sub.add_parser(
        "analyse", aliases=["analyze"], help="clearance summary: flutter, flutter margin, gain and phase margins"
    )
    an.add_argument("case")
    an.add_argument("--q-max", type=float)
    an.add_argument("--q-design", type=float)
    an.add_argument("--report", help="folder for a markdown summary, root loci and damping/frequency pictures")
    an.add_argument("--max-omega", type=float, help="upper limit of the root-locus frequency axis [rad/s]")
    an.set_defaults(func=cmd_analyse)

    nx = sub.add_parser("import-nastran", help="import a NASTRAN SOL 145 run (deck, QHH in OP4, f06) as a case")
    nx.add_argument("deck")
    nx.add_argument("--op4", required=True, help="QHH matrices (ASCII or binary OP4)")
    nx.add_argument("--f06", required=True, help="f06 with the real eigenvalue table")
    nx.add_argument("--mach", type=float, required=True)
    nx.add_argument("-o", "--output", required=True, help="case YAML to write")
    nx.add_argument("--units", default="SI", choices=["SI", "in-lb-s"])
    nx.add_argument("--n-lags", type=int, default=6, help="minimum-state lag roots (default 6)")
    nx.add_argument("--k-max", type=float, default=2.0, help="fit the tables up to this reduced frequency")
    nx.add_argument("--exact-k", type=float, nargs="*", help="tabulated k where the fit is exact (besides 0)")
    nx.set_defaults(func=cmd_import_nastran)

    f = sub.add_parser("flutter", help="flutter dynamic pressure, frequency and every crossing")
    f.add_argument("case")
    f.add_argument("--q-max", type=float)
    f.add_argument("--density", type=float, help="matched point: airspeed V_f at which flutter occurs at this density")
    f.add_argument("--json", action="store_true")
    f.set_defaults(func=cmd_flutter)

    m = sub.add_parser("margins", help="gain and phase margins of every nonzero gain at q_design")
    m.add_argument("case")
    m.add_argument("--q-design", type=float)
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=cmd_margins)

    s = sub.add_parser("sensitivities", help="analytic derivatives of q_f, omega_f and the margins")
    s.add_argument("case")
    s.add_argument("--q-max", type=float)
    s.add_argument("--q-design", type=float)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_sensitivities)

    r = sub.add_parser("fit", help="fit and store the rational approximation; error table and picture")
    r.add_argument("case")
    r.add_argument("--png", help="picture of tabulated vs fitted terms (default: beside the stored fit)")
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=cmd_fit)

    rl = sub.add_parser("rootlocus", help="picture of the closed-loop root loci over q")
    rl.add_argument("case")
    rl.add_argument("--q-max", type=float)
    rl.add_argument("-o", "--output", help="PNG file (default: <case>-rootlocus.png beside the case)")
    rl.add_argument("--vg", help="also write damping and frequency versus q to this PNG")
    rl.add_argument("--n-q", type=int, default=121, help="sweep points (refined adaptively)")
    rl.add_argument("--max-omega", type=float, help="upper limit of the frequency axis [rad/s]")
    rl.add_argument("--density", type=float, help="matched-point sweep over V at this density (V-g plot over V)")
    rl.set_defaults(func=cmd_rootlocus)
    sw = sub.add_parser("sweep", help="flutter clearance and margins over many conditions (serial, process pool, dask)")
    sw.add_argument("spec", help="sweep spec (omase-sweep/1 YAML)")
    sw.add_argument("--executor", choices=["serial", "process", "dask"], help="override the spec's executor")
    sw.add_argument("--workers", type=int, help="override the spec's worker count")
    sw.add_argument("--scheduler", help="dask scheduler address (default: a LocalCluster)")
    sw.add_argument("--json", action="store_true", help="print the rows as JSON")
    sw.set_defaults(func=cmd_sweep)
    bn = sub.add_parser("bench", help="benchmarks: eigen-solutions per flutter point, gradients vs FD, model size")
    bn.add_argument("--quick", action="store_true", help="smaller N and model sizes, design --quick (< 3 min)")
    bn.add_argument("--json", action="store_true", help="print the JSON result")
    bn.add_argument("--report", help="write the markdown report here (default: reports/benchmarks.md for a full run)")
    bn.add_argument("--root", default=".", help="the omase checkout (cases/ and reports/), default .")
    bn.set_defaults(func=cmd_bench)
    ds = sub.add_parser("design", help="run a case directory's design study end to end (its design.py) and its report")
    ds.add_argument("dir", nargs="?", default="cases/afw_like", help="case directory with a design.py")
    ds.add_argument("--quick", action="store_true", help="a few iterations per optimisation (smoke test)")
    ds.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ds.add_argument("--out", help="report directory (default: the study's own, reports/<case>)")
    ds.set_defaults(func=cmd_design)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``omase`` console script."""
    from threadpoolctl import threadpool_limits

    args = build_parser().parse_args(argv)
    try:
        # Small dense eigenproblems: one BLAS thread is fastest and repeatable (PEERS.md).
        with threadpool_limits(limits=int(os.environ.get("OMASE_BLAS_THREADS", "1")), user_api="blas"):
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
    except Exception as exc:  # a bug: one line unless asked for the traceback
        if os.environ.get("OMASE_DEBUG"):
            raise
        _eprint(f"omase: internal error: {type(exc).__name__}: {exc} (set OMASE_DEBUG=1 for the traceback)")
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
