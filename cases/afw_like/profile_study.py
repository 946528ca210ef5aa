"""Where one AFW-like study spends its time: the script run under cProfile, the cumulative seconds of each activity.

    python cases/afw_like/profile_study.py study_ks --maxiter 3 --scan 5 --out /tmp/ks

Everything after the study's name goes to the study (``--out`` elsewhere keeps the committed reports). The rows
overlap: the exact solution is part of every verification and of every refit (the automatic fit verifies its
candidates), the eigen-solutions are part of everything. The table in docs/benchmarks.md comes from this script.
"""

from __future__ import annotations

import cProfile
import pstats
import runpy
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

# (row, file suffix, function name): the activity is the cumulative time of that function.
ACTIVITIES = (
    ("driver runs (evaluations and gradients)", "openmdao/core/problem.py", "run_driver"),
    ("verification of the final designs", "omase/om/verified.py", "verify_design"),
    ("refits (automatic fit, verified candidates)", "omase/autofit.py", "auto_fit"),
    ("exact solution: flutter", "omase/stability/frequency_domain.py", "exact_flutter"),
    ("exact solution: margins", "omase/stability/frequency_domain.py", "exact_margins"),
    ("state space: flutter sweeps", "omase/stability/flutter.py", "flutter"),
    ("state space: margins", "omase/stability/margins.py", "margins"),
    ("flutter-only path (the start of min J, filter, structure)", "study_flutter_path.py", "flutter_path"),
    ("fresh modal analysis check", "study_structure.py", "fresh_check"),
    ("pictures", "omase/outputs.py", "save_png"),
    ("dense eigen-solutions", "omase/stability/eigen.py", "eig_lr"),
)


def activity_seconds(stats: pstats.Stats) -> list[tuple[str, float, int]]:
    """(row, cumulative seconds, calls) of every activity that ran."""
    out = []
    for row, suffix, name in ACTIVITIES:
        hits = [(v[3], v[1]) for (f, _, fn), v in stats.stats.items() if fn == name and f.endswith(suffix)]
        if hits:
            out.append((row, max(h[0] for h in hits), sum(h[1] for h in hits)))
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or not (HERE / f"{argv[0]}.py").is_file():
        print(
            "profile_study.py: give a study script of cases/afw_like (e.g. study_ks) and its options", file=sys.stderr
        )
        return 2
    script = HERE / f"{argv[0]}.py"
    sys.argv = [str(script), *argv[1:]]
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    try:
        runpy.run_path(str(script), run_name="__main__")
    except SystemExit as e:
        if e.code not in (0, 3, None):  # 3: the study ran to the end with designs that are not cleared
            raise
    finally:
        prof.disable()
    wall = time.perf_counter() - t0
    print(f"| {argv[0]} ({' '.join(argv[1:])}) | s | calls |\n|---|---|---|")
    print(f"| total (wall, under the profiler) | {wall:.1f} | |")
    for row, s, n in activity_seconds(pstats.Stats(prof)):
        print(f"| {row} | {s:.1f} | {n} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
