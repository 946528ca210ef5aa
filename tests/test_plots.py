"""Pictures an engineer can read: the axes show what the plot is for (each figure is captured before it is saved)."""

from __future__ import annotations

import numpy as np
import pytest

import omase.plots as plots
from omase_test_support import ROOT


@pytest.fixture
def captured(monkeypatch):
    figs = []

    def keep(fig, path):
        figs.append(fig)
        return path

    monkeypatch.setattr(plots, "_save", keep)
    return figs


def test_the_bah_vg_plot_shows_the_elastic_crossing(captured, tmp_path):
    """The BAH V-g damping axis reached 2e12 (g = 2 Re/|Im| of a rigid-body root at 1.3e-4 rad/s): the flutter
    crossing at 394 m/s (docs/benchmarks.md: NASTRAN ~394 m/s, exact 394.14 m/s) could not be seen."""
    from omase.analysis import model_of
    from omase.case import load_case
    from omase.stability.flutter import matched_flutter

    case = load_case(ROOT / "cases" / "bah" / "bah.yaml")
    res = matched_flutter(model_of(case, lambda _m: None), 1.225, case.q_max)
    plots.damping_frequency(res, tmp_path / "vg.png")
    damping = captured[0].axes[0]
    lo, hi = damping.get_ylim()
    assert lo < 0 < hi < 5  # elastic branches have |g| of order 0.1..1
    assert res.V_f == pytest.approx(394.14, rel=0.005)  # state space within 0.5 % of the exact benchmark value
    crossing = [
        line for line in damping.get_lines() if np.any(np.diff(np.sign(np.nan_to_num(line.get_ydata(), nan=-1.0))) > 0)
    ]
    assert crossing  # a branch that goes from stable to unstable is drawn inside the axis


def test_fit_panels_start_at_k_zero(captured, tmp_path):
    """The symlog k axis gave a quarter of each panel to negative k."""
    from omase.case import load_case
    from omase.fits import load_or_fit

    case = load_case(ROOT / "cases" / "typical_section" / "ase.yaml")
    rfa = load_or_fit(case)
    Q = np.concatenate([case.Qs, case.Qc], axis=2)
    plots.rfa_fit(case.k, Q, rfa, tmp_path / "fit.png")
    assert all(ax.get_xlim()[0] == 0.0 for ax in captured[0].axes)


def test_the_sweep_plot_keeps_coinciding_curves_apart_and_has_units(tmp_path, monkeypatch):
    """Two cases with the same q_f hid three legend entries (same colour and style); the y axis had no unit."""
    import matplotlib.pyplot as plt

    import omase.sweep as sw

    figs = []
    monkeypatch.setattr(plt, "close", lambda fig: figs.append(fig))
    rows = [
        {"case": f"{c}.yaml", "gains": g, "q_design": qd, "q_f": 60000.0, "cleared": qd < 40000, "error": ""}
        for c in ("ase", "ase2")
        for g in ("half", "nominal")
        for qd in (20000.0, 40000.0)
    ]
    sw.clearance_plot(rows, tmp_path / "sweep.png", 0.44, "Pa")
    ax = figs[0].axes[0]
    curves = [line for line in ax.get_lines() if not line.get_label().startswith(("_", "q_f ="))]
    assert len(curves) == 4 and len({(c.get_color(), c.get_linestyle()) for c in curves}) == 4
    assert "[Pa]" in ax.get_ylabel() and "[Pa]" in ax.get_xlabel()


def test_root_locus_curves_do_not_depend_on_which_root_tracking_followed_after_a_split():
    """A conjugate pair that meets on the real axis and splits: which real root each tracked branch follows is
    decided by round-off (another CPU picks the other). The plotted curves are the same either way."""
    from omase.plots import _pair_traces

    t = np.linspace(0.0, 2.0, 21)
    im = np.maximum(1.0 - t, 0.0) * 5.0  # complex until t = 1, then real
    re = -1.0 + np.where(t > 1.0, t - 1.0, 0.0)  # split: one root goes right, the other left
    up = -1.0 + np.where(t > 1.0, t - 1.0, 0.0) + 1j * im
    lo = -1.0 - np.where(t > 1.0, t - 1.0, 0.0) - 1j * im
    other = np.full_like(t, -30.0 + 0j)
    lam = np.stack([up, lo, other], axis=1)
    swapped = lam.copy()
    after = t > 1.0
    swapped[after, 0], swapped[after, 1] = lam[after, 1], lam[after, 0]  # the other machine's tracking
    a, b = _pair_traces(lam, 0), _pair_traces(swapped, 0)
    assert len(a) == len(b) == 2
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    # The first curve is the upper root, then the right real root; the second is the left root where real.
    np.testing.assert_array_equal(a[0], np.where(after, re + 0j, up))
    real = im == 0.0  # from t = 1 (the double root) on
    assert np.all(np.isnan(a[1][~real].real)) and np.allclose(a[1][real].real, -1.0 - (t[real] - 1.0))
