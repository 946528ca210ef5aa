"""The AFW-like design study end to end: every study of this directory, then reports/afw_like/README.md.

    omase design cases/afw_like [--quick] [--jobs 2] [--out DIR]
    python cases/afw_like/design.py [--quick] [--jobs 2] [--out DIR]

Runs the case report (``omase analyse``), the start point (Table 2, Fig. 2), the flutter-only path
(Figs. 3-7), the J minimisation with steepest descent and SLSQP (Figs. 8-9, Table 3), the structure/control
design and the q_f-versus-KS comparison, in parallel over ``--jobs`` processes (one BLAS thread each),
with one progress line per finished study; each study's own output goes to ``DIR/histories/<study>.log``.
``--quick`` cuts every optimisation to a few iterations (for tests; the numbers are then not the report's).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import multiprocessing
import os
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

# (study, arguments, arguments with --quick); the longest first so two workers finish together.
STUDIES = [
    ("study_structure", [], ["--maxiter", "3", "--weights", "1"]),
    ("study_min_j", [], ["--maxiter", "3", "--slsqp-maxiter", "3"]),
    ("study_ks", [], ["--maxiter", "3", "--scan", "5"]),
    ("study_flutter_path", [], []),
    ("study_start", [], []),
    ("analyse", [], []),
]
REPORTS = [
    ("The case", "afw_like.md"),
    ("1. Start point: Table 2 and the root loci (Fig. 2)", "start.md"),
    ("2. Design for flutter margin only (Figs. 3-7)", "flutter_path.md"),
    ("3-4. Minimise J: steepest descent and SLSQP (Figs. 8-9, Table 3)", "min_j.md"),
    ("5. Simultaneous structure/control design", "structure.md"),
    ("6. Smooth constraint alternative: KS damping", "ks.md"),
]


def _run(name: str, argv: list[str], out: Path) -> tuple[str, float, int]:
    """One study in a worker process, its output to ``out/histories/<name>.log``."""
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    log = io.StringIO()
    with threadpool_limits(1), contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        try:
            rc = _study(name, argv, out)
        except Exception as exc:  # one failed study must not lose the others: its log says why
            import traceback

            traceback.print_exc()
            print(f"{name} failed: {type(exc).__name__}: {exc}")
            rc = 1
    (out / "histories").mkdir(parents=True, exist_ok=True)
    (out / "histories" / f"{name}.log").write_text(log.getvalue())
    return name, time.perf_counter() - t0, int(rc or 0)


def _study(name: str, argv: list[str], out: Path) -> int:
    """Run one study's ``main`` (or the case report) and return its exit status."""
    if name == "analyse":
        from omase.cli import main as cli

        rel = os.path.relpath  # the report names the command as typed from the repository
        return cli(["analyse", rel(HERE / "afw_like.yaml"), "--report", rel(out), "--max-omega", "400"])
    spec = importlib.util.spec_from_file_location(f"afw_like_{name}", HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.main([*argv, "--out", str(out)])


def _last_line(out: Path, name: str) -> str:
    lines = (out / "histories" / f"{name}.log").read_text().strip().splitlines()
    return lines[-1] if lines else "no output"


def _anchor(title: str) -> str:
    """GitHub's heading anchor: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^a-z0-9 _-]", "", title.lower()).replace(" ", "-")


def readme(out: Path, seconds: float, quick: bool) -> Path:
    """``out/README.md``: every study's report in the paper's order."""
    from omase.case import write_atomic_text

    lines = [
        "# AFW-like wing: the paper's design study, and beyond",
        "",
        "Regenerated end to end by `omase design cases/afw_like` "
        f"({seconds:.0f} s on this machine{', --quick: shortened runs, not the report numbers' if quick else ''}).",
        "Not the AFW data: every table carries the paper's number for the same quantity in brackets where it",
        "has one, so the trends can be compared; the wing differs, the method does not.",
        "",
    ]
    lines += [f"- [{title}](#{_anchor(title)})" for title, _ in REPORTS]
    for title, name in REPORTS:
        body = (out / name).read_text().splitlines() if (out / name).is_file() else ["(not run)"]
        if body and body[0].startswith("# "):
            body = body[1:]
        lines += ["", f"## {title}", *[("#" + x if x.startswith("#") else x) for x in body]]
    path = out / "README.md"
    write_atomic_text(path, "\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="omase design", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few iterations per optimisation (tests)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "afw_like", help="report directory")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    failed = []
    print(f"omase design: {len(STUDIES)} studies of the AFW-like wing on {args.jobs} processes -> {out}", flush=True)
    with ProcessPoolExecutor(max_workers=max(1, args.jobs), mp_context=multiprocessing.get_context("fork")) as pool:
        futs = [pool.submit(_run, n, q if args.quick else a, out) for n, a, q in STUDIES]
        for k, f in enumerate(as_completed(futs), 1):
            name, dt, rc = f.result()
            if rc:
                failed.append(name)
            state = "done" if rc == 0 else f"FAILED (exit {rc}: {_last_line(out, name)}; see histories/{name}.log)"
            print(f"  [{k}/{len(STUDIES)}] {name:20s} {state} in {dt:5.1f} s", flush=True)
    path = readme(out, time.perf_counter() - t0, args.quick)
    print(f"wrote {path} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
