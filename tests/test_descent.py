"""The constrained steepest-descent step (omase.descent) against its closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from omase.descent import descent_step, merit


def test_without_a_binding_constraint_it_is_the_papers_step():
    g = np.array([3.0, -4.0])
    st = descent_step(g, np.array([5.0]), np.array([[1.0, 0.0]]), 0.1)
    assert np.allclose(st.delta, -0.1 * g / 5.0, rtol=0, atol=1e-15)
    assert np.all(st.multipliers == 0.0)


def test_an_active_constraint_projects_the_step_onto_its_tangent():
    # Rosen's projection: delta = p - a (a.p) / |a|^2 where the paper's step p would cross c = a.x >= 0.
    g, a, s = np.array([1.0, 2.0]), np.array([1.0, 1.0]), 0.2
    p = -s * g / np.linalg.norm(g)
    st = descent_step(g, np.array([0.0]), a[None, :], s)
    assert np.allclose(st.delta, p - a * (a @ p) / (a @ a), rtol=0, atol=1e-12)
    # grad f = lambda a + (tangential part): the multiplier of f's gradient on the constraint, a.g / |a|^2
    assert st.multipliers[0] == pytest.approx((a @ g) / (a @ a), rel=1e-9)
    assert st.mu >= 10 * st.multipliers[0]  # the merit weight is above the multiplier


def test_a_violated_constraint_is_restored_at_most_a_step_at_a_time():
    g, a, s = np.array([0.0, 1.0]), np.array([[1.0, 0.0]]), 0.1
    near = descent_step(g, np.array([-0.05]), a, s)  # violated by less than a step: fully restored (linearised)
    assert near.delta[0] == pytest.approx(0.05, abs=1e-12) and near.delta[1] == pytest.approx(-0.1, abs=1e-12)
    far = descent_step(g, np.array([-1.0]), a, s)  # violated by 10 steps: pushed back by one step
    assert far.delta[0] == pytest.approx(0.1, abs=1e-12)
    half = descent_step(g, np.array([-1.0]), a, s / 2)  # and a halved step halves the restoration
    assert half.delta[0] == pytest.approx(0.05, abs=1e-12)


def test_an_equality_is_held_both_ways():
    g, a = np.array([-1.0, 0.0]), np.array([[1.0, 0.0]])
    st = descent_step(g, np.array([0.0]), a, 0.1, equality=np.array([True]))
    assert np.allclose(st.delta, 0.0, atol=1e-12)  # the gradient is normal to h = 0: no step along it
    assert st.multipliers[0] == pytest.approx(-1.0, rel=1e-9)  # grad f = nu a with a free sign


def test_merit_counts_violations_only():
    c, eq = np.array([0.5, -0.25, -0.1]), np.array([False, False, True])
    assert merit(2.0, c, 4.0, eq) == pytest.approx(2.0 + 4.0 * (0.25 + 0.1), rel=1e-15)
