"""`omase sweep`, `omase bench` and `omase design`: the long runs."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..errors import CaseError
from .common import EXIT_NOT_CLEARED, eprint, workers_option


def cmd_sweep(args) -> int:
    """Run a sweep spec; one progress line per finished tenth on stderr, a summary or JSON on stdout."""
    from ..sweep import load_spec, run_sweep

    spec = load_spec(args.spec)
    if args.executor:
        spec.executor = args.executor
    if args.workers is not None:
        spec.workers = workers_option(args.workers, "--workers")
    if args.scheduler:
        spec.executor, spec.scheduler = "dask", args.scheduler
    if args.no_verify:
        spec.without_verification()
    n = len(spec.tasks)
    step = max(1, n // 10)
    t0 = time.perf_counter()

    def progress(i, total):
        if i % step == 0 or i == total:
            eprint(f"omase sweep: {i}/{total} conditions ({time.perf_counter() - t0:.1f} s)")

    eprint(f"omase sweep: {n} conditions on {spec.executor} ({spec.workers} workers)")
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
        eprint(f"omase sweep: {len(bad)} of {n} conditions failed")
    return EXIT_NOT_CLEARED if (bad or cleared < n) else 0


def cmd_bench(args) -> int:
    """Run the benchmarks (progress on stderr); JSON or a summary on stdout; the report for full runs."""
    from ..bench import report, run
    from ..outputs import target, write_atomic_text

    root = Path(args.root).resolve()
    if not (root / "cases" / "afw_like" / "afw_like.yaml").is_file():
        raise CaseError(str(root), "--root", "not an omase checkout (cases/afw_like/afw_like.yaml missing)")
    path = args.report or (None if args.quick else str(root / "reports" / "benchmarks.md"))
    if path:
        target(path, "--report")
    t0 = time.perf_counter()
    res = run(root, args.quick, lambda msg: eprint(f"omase bench [{time.perf_counter() - t0:5.0f} s] {msg}"))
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
    workers_option(args.jobs, "--jobs")
    spec = importlib.util.spec_from_file_location(f"omase_design_{d.resolve().name}", script)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # worker processes find the study's functions by module name
    spec.loader.exec_module(mod)
    argv = ["--jobs", str(args.jobs)] + (["--quick"] if args.quick else []) + (["--out", args.out] if args.out else [])
    argv += ["--force"] if args.force else []
    argv += ["--no-verify"] if args.no_verify else []
    argv += ["--quiet"] if args.quiet else []
    argv += ["--native-simd"] if args.native_simd else []
    return int(mod.main(argv) or 0)
