"""The AFW-like design study end to end: every study of this directory, then reports/afw_like/README.md.

    omase design cases/afw_like [--quick] [--jobs 2] [--out DIR]
    python cases/afw_like/design.py [--quick] [--jobs 2] [--out DIR]

Runs the case report (``omase analyse``), the start point (Table 2, Fig. 2), the flutter-only path
(Figs. 3-7), the J minimisation with steepest descent and SLSQP (Figs. 8-9, Table 3), the structure/control
design, the q_f-versus-KS comparison and the notch/roll-off control law, in parallel over ``--jobs`` processes
(one BLAS thread each), with one progress line per finished study; each study's own output goes to
``DIR/histories/<study>.log``.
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
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from omase.outputs import write_atomic_text
from omase.reproducible import PIN_FLAG, is_pinned, pinned_environment

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

# (study, arguments, arguments with --quick). The flutter-only path (3-6 s) goes first: the minimum-J, filter and
# structure studies start from it and read it from the run's memo when it is there (PATH_STUDIES; else each computes
# it itself, the same path: it is deterministic). The structure study's runs are independent, so it runs in two parts
# (part B, the w = 0.25 run, alone; part A, the control-only and w = 4 runs), one on each worker, and its report is
# written from both. With --quick the jobs are handed out in this order (part B, 24-27 s, is the longest job: the
# other seven take 30 s of CPU together; 29 s wall in a slow hour); without, in FULL_ORDER.
STUDIES = [
    ("study_flutter_path", [], []),
    (
        "study_structure_b",
        ["--no-control-only", "--weights", "0.25"],
        ["--no-control-only", "--maxiter", "3", "--weights", "1"],
    ),
    ("study_structure_a", ["--weights", "4"], ["--maxiter", "3", "--weights"]),
    ("study_filter", [], ["--maxiter", "3", "--maxiter-joint", "3"]),
    ("study_ks", [], ["--maxiter", "3", "--scan", "5"]),
    ("study_min_j", [], ["--maxiter", "3", "--slsqp-maxiter", "3"]),
    ("study_start", [], []),
    ("analyse", [], []),
]
# The order the workers take the jobs in. Full runs (2-core AMD EPYC 9005, pinned kernels, a slow hour, after the
# filter study's FM bound): structure part A 73 s, KS 60 s, structure part B 40 s, filter 31 s, minimum J 22 s,
# path 6 s, the rest 2 s (234 s of CPU): in the order above the KS study waited for part A (133 s wall); taking
# part A, then the KS and filter studies, then part B, about 120 s by those times. With --quick part B is the
# longest job (27 s against 4-8 s for each other): the order above.
FULL_ORDER = [
    "study_flutter_path",
    "study_structure_a",
    "study_ks",
    "study_filter",
    "study_structure_b",
    "study_min_j",
    "study_start",
    "analyse",
]
PATH_STUDIES = {"study_flutter_path", "study_structure_a", "study_structure_b", "study_min_j", "study_filter"}
# The structure study's runs in two parts on the two workers (its runs are independent), each saved to the run's
# scratch folder; its report is written from both when both are done.
PARTS = {"study_structure_a": "study_structure", "study_structure_b": "study_structure"}
REPORTS = [
    ("The case", "afw_like.md"),
    ("1. Start point: Table 2 and the root loci (Fig. 2)", "start.md"),
    ("2. Design for flutter margin only (Figs. 3-7)", "flutter_path.md"),
    ("3-4. Minimise J: steepest descent and SLSQP (Figs. 8-9, Table 3)", "min_j.md"),
    ("5. Simultaneous structure/control design", "structure.md"),
    ("6. Smooth constraint alternative: KS damping", "ks.md"),
    ("7. A dynamic control law: notch and roll-off designed with the gains", "filter.md"),
]


def _run(name: str, argv: list[str], out: Path, quiet: bool = False) -> tuple[str, float, int]:
    """One study in a worker process, its output to ``out/histories/<name>.log``; unless ``quiet``, one line per
    optimiser evaluation and verification round on the terminal (``omase.om.progress``)."""
    from threadpoolctl import threadpool_limits

    from omase.om.progress import set_sink

    terminal = sys.__stderr__
    set_sink(None if quiet else lambda line: print(f"    {name}: {line}", file=terminal, flush=True))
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
    write_atomic_text(out / "histories" / f"{name}.log", log.getvalue())  # atomic: a full disk keeps the old log
    return name, time.perf_counter() - t0, int(rc or 0)


def _study(name: str, argv: list[str], out: Path) -> int:
    """Run one study's ``main`` (or the case report) and return its exit status."""
    if name == "analyse":
        from omase.cli import main as cli

        rel = os.path.relpath  # the report names the command as typed from the repository
        nv = ["--no-verify"] if os.environ.get("OMASE_VERIFY") == "0" else []
        rc = cli(["analyse", rel(HERE / "afw_like.yaml"), "--report", rel(out), "--max-omega", "400", *nv])
        return 0 if rc == 3 else rc  # 3: the start law is not cleared (it flutters below q_d): the report says so
    script = PARTS.get(name, name)
    spec = importlib.util.spec_from_file_location(f"afw_like_{script}", HERE / f"{script}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.main([*argv, "--out", str(out)])


def _last_line(out: Path, name: str) -> str:
    lines = (out / "histories" / f"{name}.log").read_text().strip().splitlines()
    return lines[-1] if lines else "no output"


def _anchor(title: str) -> str:
    """GitHub's heading anchor: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^a-z0-9 _-]", "", title.lower()).replace(" ", "-")


MARKER = ".omase-report"  # written into a report folder omase owns; another non-empty folder needs --force


def designs_json(out: Path) -> tuple[Path, list[dict]]:
    """``out/designs.json``: every study's final designs (state-space and exact values side by side)."""
    import json

    records = []  # the case, its start, then the studies
    for name in ("analyse", "start", "flutter_path", "ks", "filter", "min_j", "structure"):
        f = out / "designs" / f"{name}.json"
        if f.is_file():
            records += json.loads(f.read_text())
    path = out / "designs.json"
    write_atomic_text(path, json.dumps(records, indent=1) + "\n")
    return path, records


def readme(out: Path, quick: bool, records: list[dict]) -> Path:
    """``out/README.md``: every study's report in the paper's order, and the verified final designs."""

    ok = sum(1 for r in records if r["verified"])
    n_clear = sum(1 for r in records if r.get("cleared"))
    opt = [r for r in records if "optimality" in r]
    n_conv = sum(1 for r in opt if r["optimality"]["converged"])
    lines = [
        "# AFW-like wing: the paper's design study, and beyond",
        "",
        "Regenerated end to end by `omase design cases/afw_like`"
        f"{' (--quick: shortened runs, not the report numbers)' if quick else ''}. Not the AFW data: the wing has",
        "the paper's layout, its numbers differ; the paper's values are given beside ours for the trends.",
        "",
        "Every number below comes from the state-space model and is checked against the exact frequency-domain",
        "solution of the tabulated doublet-lattice Q(ik) (`omase.verification`); the exact value stands beside",
        "it in brackets. Every optimisation is an optimise - verify - refit loop (`omase.om.optimise_verified`):",
        "where the fit no longer holds at a design the optimiser reached, it is refitted at that design's",
        f"critical reduced frequencies and the run goes on from there. Verified final designs: {ok} of {len(records)}",
        "(all listed, with the state-space and exact values, in [`designs.json`](designs.json)).",
        "",
        'A design is cleared by the rule of `omase analyse` (docs/conventions.md, "Instabilities and clearance"): in',
        "the exact solution no instability of any kind (flutter, or a zero-frequency root such as the roll",
        "subsidence destabilised past a control reversal) below (1 + 0.44) q_d, no root unstable at q_d, every",
        f"margin met. Cleared: {n_clear} of {len(records)}. Optimisation ends at a first-order optimum (the KKT",
        f"residual in the driver's scaled variables, `omase.optimality`): {n_conv} of {len(opt)}.",
        "",
        "| study | design | q_f [psi] | exact q_f | lowest instability, exact [psi] | verified | cleared | converged |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def f(v, sp=".3f"):
        return "none" if v is None else format(v, sp)

    for r in records:
        li = r["lowest_instability"]
        inst = "none" if li["q_exact"] is None else f"{li['q_exact']:.3f} ({li['kind_exact']})"
        conv = "-" if "optimality" not in r else ("yes" if r["optimality"]["converged"] else "NO")
        lines.append(
            f"| {r['study']} | {r['design']} | {f(r['q_f'])} | {f(r['q_f_exact'])} | {inst} | "
            f"{'yes' if r['verified'] else 'NO: ' + '; '.join(r['problems'][:2])} | "
            f"{'yes' if r['cleared'] else 'NO: ' + (r['reasons'][0] if r['reasons'] else '')} | {conv} |"
        )
    if any(r["q_f"] is None or r["q_f_exact"] is None for r in records):
        from omase.case import load_case

        q_max = load_case(HERE / "afw_like.yaml").q_max
        lines += ["", f"none: no flutter below the case's q_max = {q_max:g} psi."]
    lines.append("")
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
    ap.add_argument("--force", action="store_true", help="write into a non-empty folder omase did not write")
    ap.add_argument("--no-verify", action="store_true", help="skip the exact check of the designs (the reports say so)")
    ap.add_argument("--quiet", action="store_true", help="no line per optimiser evaluation (default: one on stderr)")
    ap.add_argument(
        "--native-simd",
        action="store_true",
        help="this CPU's fastest numpy and OpenBLAS kernels (AVX-512 where present) instead of the AVX2 ones every "
        "x86-64 machine shares (default: pinned): round-off, and with it unconverged designs, then differ by machine",
    )
    argv = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(argv)
    if not args.native_simd and not is_pinned():
        env, note = pinned_environment()
        if env.get(PIN_FLAG) == "1":  # the libraries read the pin when they load: the studies run in a new process
            return subprocess.call([sys.executable, str(Path(__file__).resolve()), *argv], env=env)
        print(f"omase design: {note}", flush=True)
    out = args.out.resolve()
    if args.no_verify:
        os.environ["OMASE_VERIFY"] = "0"  # the studies (and their worker processes) read it
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file() and not args.force:
        print(
            f"omase: error: --out: {out} is not empty and was not written by omase design (no {MARKER}); "
            "choose an empty folder or pass --force",
            file=sys.stderr,
        )
        return 2
    from omase.errors import CaseError
    from omase.outputs import folder

    try:
        folder(out, "--out")
    except CaseError as exc:
        print(f"omase: error: {exc}", file=sys.stderr)
        return 2
    write_atomic_text(out / MARKER, "written by omase design; its files are regenerated on every run\n")
    t0 = time.perf_counter()
    failed = []
    n_studies = len({PARTS.get(n, n) for n, _, _ in STUDIES})
    print(f"omase design: {n_studies} studies of the AFW-like wing on {args.jobs} processes -> {out}", flush=True)
    if is_pinned():
        print(f"  {pinned_environment()[1]}", flush=True)
    scratch = tempfile.TemporaryDirectory(prefix="omase-design-")  # private (0700), removed at the end
    memo = ["--path-memo", str(Path(scratch.name) / "flutter_path.pickle")]
    with (
        scratch,
        ProcessPoolExecutor(max_workers=max(1, args.jobs), mp_context=multiprocessing.get_context("fork")) as pool,
    ):
        parts = {n: Path(scratch.name) / f"{n}.pickle" for n in PARTS}
        futs = [
            pool.submit(
                _run,
                n,
                [
                    *(q if args.quick else a),
                    *(memo if n in PATH_STUDIES else []),
                    *(["--save", str(parts[n])] if n in parts else []),
                ],
                out,
                args.quiet,
            )
            for n, a, q in (STUDIES if args.quick else sorted(STUDIES, key=lambda x: FULL_ORDER.index(x[0])))
        ]
        n_jobs = len(STUDIES) + 1  # and the structure study's report from its parts

        def done(k: int, name: str, dt: float, rc: int) -> None:
            if rc:
                failed.append(name)
            state = "done" if rc == 0 else f"FAILED (exit {rc}: {_last_line(out, name)}; see histories/{name}.log)"
            print(f"  [{k}/{n_jobs}] {name:20s} {state} in {dt:5.1f} s", flush=True)

        for k, f in enumerate(as_completed(futs), 1):
            done(k, *f.result())
        if not any(n in failed for n in parts):
            done(n_jobs, *_run("study_structure", ["--merge", *map(str, parts.values())], out, args.quiet))
    dpath, records = designs_json(out)
    path = readme(out, args.quick, records)
    n_ok = sum(1 for r in records if r["verified"])
    print(f"wrote {path} and {dpath.name} ({time.perf_counter() - t0:.0f} s)", flush=True)
    n_clear = sum(1 for r in records if r.get("cleared"))
    print(
        f"summary: {len(records)} final designs, {n_ok} verified against the exact solution, {n_clear} cleared",
        flush=True,
    )
    for r in records:
        li = r["lowest_instability"]
        q = "none" if li["q_exact"] is None else f"{li['q_exact']:.3f}"  # none: nothing below the case's q_max
        kind = f" ({li['kind_exact']})" if li["kind_exact"] else ""
        state = ("verified" if r["verified"] else "NOT verified") + (", cleared" if r["cleared"] else ", NOT cleared")
        if "optimality" in r and not r["optimality"]["converged"]:
            state += ", NOT converged"
        print(f"  {r['study']:13s} {r['design']:40s} lowest instability {q:>6} psi{kind} (exact)  {state}")
    if failed:
        return 1
    return 0 if n_ok == len(records) else 3


if __name__ == "__main__":
    sys.exit(main())
