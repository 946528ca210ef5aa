"""Large-model path (omase.stability.reduced) against the dense full-model solver: the AFW-like wing
augmented to 100 states (synthetic higher modes and lags). The reduced sweep locates each crossing and
the full-model Newton refinement makes it the full model's: q_f, omega_f and the margins agree with the
dense solution to round-off, and so do the derivatives (from the full left and right eigenvectors)."""

from __future__ import annotations

import numpy as np
import pytest

from omase.analysis import model_of
from omase.bench import augmented_model
from omase.case import load_case
from omase.stability.flutter import flutter
from omase.stability.margins import margins
from omase.stability.reduced import flutter_reduced, margins_reduced
from omase.stability.sensitivity import flutter_q_derivatives
from omase.statespace import eigen_derivatives
from omase_test_support import ROOT

G = np.array([[0.0], [-0.062], [0.0], [-0.0323]])


@pytest.fixture(scope="module")
def model():
    case = load_case(ROOT / "cases" / "afw_like" / "afw_like.yaml")
    return augmented_model(model_of(case), 100)


def test_flutter_and_its_derivatives_equal_the_dense_solution(model):
    dense = flutter(model, 6.0, G=G)
    red = flutter_reduced(model, 6.0, G=G, q_design=1.5)
    assert red.basis.shape[1] < model.n
    assert red.q_f == pytest.approx(dense.q_f, rel=1e-9)
    assert red.omega_f == pytest.approx(dense.omega_f, rel=1e-9)
    d = [
        flutter_q_derivatives(eigen_derivatives(f.pencil, f.q_f, f.G, f.critical.lam, f.critical.x, f.critical.y))
        for f in (dense, red)
    ]
    assert np.allclose(d[1].Ks, d[0].Ks, rtol=1e-6, atol=1e-8 * np.abs(d[0].Ks).max())
    assert np.allclose(d[1].G, d[0].G, rtol=1e-6)


def test_margins_equal_the_dense_solution(model):
    dense = margins(model, 1.5, G=G, loops=[(3, 0)])
    red = margins_reduced(model, 1.5, G, flutter_reduced(model, 6.0, G=G, q_design=1.5).basis, loops=[(3, 0)])
    for key in ("gm_pos", "gm_neg", "pm_pos", "pm_neg"):
        a, b = getattr(dense.loops[0], key).value, getattr(red.loops[0], key).value
        assert (a is None) == (b is None), key
        if a is not None:
            assert b == pytest.approx(a, rel=1e-8), key


def test_each_margin_is_refined_on_one_full_model_factorisation(model):
    """A gain or phase family changes F and E through one actuator column and one sensor row, so the Newton steps of
    the full-model refinement share the first step's LU (Sherman-Morrison, inverse iteration at a fixed shift): one
    factorisation per margin instead of one per step (two or three), the margins the dense ones (above)."""
    red = margins_reduced(model, 1.5, G, flutter_reduced(model, 6.0, G=G, q_design=1.5).basis, loops=[(1, 0), (3, 0)])
    crossings = [getattr(lp, k).crossing for lp in red.loops for k in ("gm_pos", "gm_neg", "pm_pos", "pm_neg")]
    assert [c.n_eig for c in crossings if c is not None] == [1] * sum(c is not None for c in crossings)
