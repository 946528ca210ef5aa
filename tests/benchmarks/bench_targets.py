"""Benchmark targets of omase (not in the default test run: `python -m pytest tests/benchmarks/bench_targets.py`).

Timings on shared machines are noisy: these check ratios and counts measured side by side, and the
absolute targets of the issue (n = 1000 under 5 s, design under 3 minutes) with the margin stated there.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from omase import bench

ROOT = Path(__file__).resolve().parents[2]


def test_newton_needs_at_most_eight_eigen_solutions_per_flutter_point():
    rows = bench.eig_per_flutter_point(ROOT)
    for name, r in rows.items():
        assert r["newton"] <= 8 < r["bisection"], name
        assert r["q_f"] == pytest.approx(r["q_f_bisection"], rel=1e-8), name


def test_gradient_is_at_least_100_times_faster_than_finite_differences_at_N_100():
    g = bench.grad_vs_fd(ROOT, [100])
    v = g["N"][100]
    assert v["ratio"] >= 100
    assert v["fd_rel_diff"] < 1e-4  # the analytic derivatives are the finite differences' limit


def test_thousand_states_flutter_margins_and_gradients_under_5_s():
    r = bench.model_size_subprocess(1000, ROOT, dense_check=False)
    assert r["reduced"]["total_s"] < 5.0 * 1.1  # 10 % for machine noise


def test_design_study_under_3_minutes():
    assert bench.design_seconds(ROOT, quick=False) < 180.0
