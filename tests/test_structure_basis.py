"""The multi-design modal basis (omase.structure.basis) against fresh FE modal analyses of designs far from the
baseline: the reference is scipy's full FE eigen-solution at each design, independent of the basis."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from omase.structure.basis import multi_design_basis, sample_designs
from omase.structure.beam import Beam, assemble, modal_analysis

N_EL, N_MODES, ZONES = 16, 5, 2


def _beam(p: np.ndarray) -> Beam:
    """A cantilever wing beam whose two spanwise zones scale EI and GJ by p[0], p[1]; p[2] scales a tip mass."""
    base = Beam.uniform(40.0, N_EL, 8e5, 6e5, 0.004, 0.05 * 20, 0.004 * 20 * 20 / 12)
    t = np.asarray(p[:ZONES])[np.arange(N_EL) * ZONES // N_EL]
    tip = (base.m[0] * 40.0) * 0.1 * p[ZONES]
    from omase.structure.beam import LumpedMass

    return Beam(
        base.y, base.EI * t, base.GJ * t, base.m, base.x_cg, base.I_alpha, base.bc, [LumpedMass(N_EL, tip, -3.0)]
    )


def _ritz_frequencies(Psi: np.ndarray, bm: Beam) -> np.ndarray:
    K, M, _ = assemble(bm)
    f = bm.free_dofs()
    P = Psi[f]
    w2 = sla.eigh(P.T @ K[np.ix_(f, f)] @ P, P.T @ M[np.ix_(f, f)] @ P, eigvals_only=True)
    return np.sqrt(w2[:N_MODES])


P0, LO, HI = np.array([1.0, 1.0, 0.0]), np.array([0.5, 0.5, 0.0]), np.array([2.0, 2.0, 1.0])


@pytest.fixture(scope="module")
def basis():
    designs = sample_designs(P0, LO, HI)
    K, M, _ = assemble(_beam(P0))
    sets = [modal_analysis(_beam(p), N_MODES).phi for p in designs]
    return multi_design_basis(sets, K, M, 12, designs)


def test_sample_designs_are_the_baseline_each_bound_and_the_corners():
    d = sample_designs(P0, LO, HI)
    # baseline; zone 1 low/high; zone 2 low/high; tip mass high (its lower bound is the baseline); all low; all high
    assert d.shape == (8, 3)
    assert np.array_equal(d[0], P0) and np.array_equal(d[-2], LO) and np.array_equal(d[-1], HI)
    assert len({tuple(x) for x in d}) == len(d)


def test_basis_is_mass_orthonormal_with_the_baseline_modes_first(basis):
    K, M, _ = assemble(_beam(P0))
    Psi = basis.Psi
    assert np.allclose(Psi.T @ M @ Psi, np.eye(basis.n), atol=1e-10)
    Kr = Psi.T @ K @ Psi
    assert np.allclose(Kr, np.diag(np.diag(Kr)), atol=1e-8 * np.abs(Kr).max())
    fresh = modal_analysis(_beam(P0), N_MODES)
    # The baseline modes lie in the span, so Rayleigh-Ritz returns them: same frequencies, same shapes.
    assert np.allclose(basis.omega[:N_MODES], fresh.omega, rtol=1e-9)
    assert np.allclose(Psi[:, :N_MODES], fresh.phi, atol=1e-7 * np.abs(fresh.phi).max())
    assert 0 < basis.dropped < 1e-2


@pytest.mark.parametrize("p", [[2.0, 0.5, 1.0], [0.5, 2.0, 0.0], [1.7, 0.6, 0.5], [0.7, 1.4, 0.8]])
def test_frequencies_at_far_designs_match_a_fresh_modal_analysis(basis, p):
    """Designs up to a factor 4 apart in zone stiffness: the basis's Rayleigh-Ritz frequencies within 0.5 % of the
    FE eigen-solution (seen: up to 0.3 %), where the baseline modes alone are off by more than 3 %."""
    bm = _beam(np.array(p))
    exact = modal_analysis(bm, N_MODES).omega
    err = np.max(np.abs(_ritz_frequencies(basis.Psi, bm) / exact - 1))
    err_baseline = np.max(np.abs(_ritz_frequencies(modal_analysis(_beam(P0), N_MODES).phi, bm) / exact - 1))
    assert err < 5e-3
    assert err_baseline > 3e-2


def test_refuses_a_basis_larger_than_the_sample_modes():
    K, M, _ = assemble(_beam(P0))
    with pytest.raises(ValueError, match="n_basis"):
        multi_design_basis([modal_analysis(_beam(P0), N_MODES).phi], K, M, N_MODES + 1)


def test_modal_analysis_keeps_the_first_bending_mode_of_a_soft_root_zone():
    """A cantilever whose first bending mode is 4e-10 of the 40-element mesh's largest eigenvalue (the Goland wing
    with its root zone at half EI and the rest at twice: a zone design of the structure study's box) is a mode,
    not a rigid-body one: its frequency is scipy's eigen-solution, not zero."""
    base = Beam.uniform(6.096, 40, 9.77e6, 0.99e6, 35.71, 0.1829, 8.64)
    bm = Beam(base.y, base.EI * np.repeat([0.5, 2, 2, 2], 10), base.GJ, base.m, base.x_cg, base.I_alpha, base.bc)
    K, M, _ = assemble(bm)
    f = bm.free_dofs()
    w2 = sla.eigh(K[np.ix_(f, f)], M[np.ix_(f, f)], eigvals_only=True)
    assert w2[0] / w2.max() < 1e-9  # below the fixed fraction that used to zero it
    # The smallest eigenvalue carries eps times the largest: 2e-16 / 4e-10 = 5e-7 of itself, 2.5e-7 of omega (seen
    # 1.6e-8 between two LAPACK drivers).
    assert modal_analysis(bm, 3).omega == pytest.approx(np.sqrt(w2[:3]), rel=1e-6)
