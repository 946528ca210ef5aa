"""Rational function approximation (Eq. 2-3): Roger, minimum-state, constraints, stored fits."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from omase.case import load_case
from omase.errors import CaseError
from omase.fits import fit_case, load_or_fit, save_fit
from omase.rfa import default_lags, fit_minimum_state, fit_roger, normalised_weights, weighted_error
from omase_test_support import CASES

K = np.array([0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7, 0.9, 1.2, 1.6, 2.0])


def synthetic_gaf(n=3, m=4, lags=(0.05, 0.13, 0.3, 0.55, 0.9, 1.4), seed=1):
    """A rational Q(ik) with full-rank lag matrices (not representable with fewer lag states)."""
    rng = np.random.default_rng(seed)
    s = 1j * K
    Q = (
        rng.normal(size=(n, m))
        + s[:, None, None] * rng.normal(size=(n, m))
        + (s * s)[:, None, None] * 0.1 * rng.normal(size=(n, m))
    )
    for p in lags:
        Q = Q + (s / (s + p))[:, None, None] * rng.normal(size=(n, m))
    return Q


def test_default_lags_match_the_zaero_rule():
    # docs/benchmarks.md section 5: -1.7 k_max (i/(n+1))^2 with k_max = 1, n = 10.
    ref = [0.01405, 0.05620, 0.1265, 0.2248, 0.3512, 0.5058, 0.6884, 0.8992, 1.138, 1.405]
    assert np.allclose(default_lags(10, 1.0), ref, rtol=2e-3)


def test_minimum_state_with_nL_lags_equals_roger_with_nL_times_n_states(generator):
    """2-DOF Theodorsen section: Roger's lag matrices are rank one (C(k) times a fixed load
    and downwash pair), so minimum-state with nL lag states reproduces Roger's nL x n states."""
    case = generator.hp1()
    Q = case.Qs
    lags = default_lags(3, 1.0)
    W = normalised_weights(Q)
    roger = fit_roger(case.k, Q, 2, lags, W)
    assert roger.n_states == 3 * 2
    for r in range(3):
        sv = np.linalg.svd(roger.E[2 * r : 2 * r + 2])[1]
        assert sv[1] < 1e-9 * sv[0]  # rank one
    # Start the alternating least squares away from Roger's solution.
    ms = fit_minimum_state(
        case.k, Q, 2, lags, W, D0=np.array([[1.0, 0.3, -0.5], [0.2, 1.0, 0.7]]), max_iter=500, tol=1e-14
    )
    assert ms.n_states == 3
    kk = np.linspace(0.0, 2.0, 101)
    assert np.allclose(ms.evaluate(kk), roger.evaluate(kk), rtol=0, atol=1e-6 * np.abs(Q).max())
    assert ms.history[-1] == pytest.approx(roger.history[-1], rel=1e-6)


def test_minimum_state_error_decreases_monotonically_and_stops():
    Q = synthetic_gaf()
    W = normalised_weights(Q)
    lags = default_lags(3, 1.0)
    fit = fit_minimum_state(K, Q, 3, lags, W, max_iter=300, tol=1e-7)
    h = fit.history
    assert len(h) >= 3
    assert np.all(np.diff(h) <= 1e-12 * h[0])  # never increases
    assert h[-1] < h[0]
    # Stop rule: it stopped because the last decrease fell below tol (not the iteration cap).
    assert fit.iterations < 300
    assert h[-2] - h[-1] <= 1e-7 * h[-2]
    assert fit.history[-1] == pytest.approx(weighted_error(Q, fit.evaluate(K), W), rel=1e-12)
    # More lag states can only fit better (Roger with the same roots is the full-rank bound).
    roger = fit_roger(K, Q, 3, lags, W)
    assert roger.history[-1] <= fit.history[-1] * (1 + 1e-9)


def test_exact_at_k0_and_at_chosen_k():
    Q = synthetic_gaf()
    lags = default_lags(3, 1.0)
    for method in ("minimum-state", "roger"):
        fitter = fit_minimum_state if method == "minimum-state" else fit_roger
        fit = fitter(K, Q, 3, lags, normalised_weights(Q), exact_k=np.array([0.3]), Q_exact=Q[[6]])
        assert np.array_equal(fit.evaluate([0.0])[0].real, Q[0].real)
        assert np.abs(fit.evaluate([0.0])[0].imag).max() == 0.0
        assert np.allclose(fit.evaluate([0.3])[0], Q[6], rtol=0, atol=1e-10 * np.abs(Q).max()), method
        free = fitter(K, Q, 3, lags, normalised_weights(Q))
        assert np.abs(free.evaluate([0.3])[0] - Q[6]).max() > 1e-6  # the constraint did something


def test_minimum_state_recovers_an_exact_rational_function():
    rng = np.random.default_rng(3)
    n, m, lags = 3, 4, np.array([0.1, 0.4, 1.0])
    s = 1j * K
    A = [rng.normal(size=(n, m)) for _ in range(3)]
    D, E = rng.normal(size=(n, 3)), rng.normal(size=(3, m))
    Q = (
        A[0]
        + s[:, None, None] * A[1]
        + (s * s)[:, None, None] * A[2]
        + np.einsum("ir,kr,rj->kij", D, s[:, None] / (s[:, None] + lags), E)
    )
    fit = fit_minimum_state(
        K, Q, n, lags, np.ones(Q.shape), D0=np.ones((n, 3)) + np.eye(n, 3), max_iter=2000, tol=1e-15
    )
    assert np.abs(fit.evaluate(K) - Q).max() < 1e-6 * np.abs(Q).max()


def test_user_weights_are_honoured(tmp_path):
    Q = synthetic_gaf()
    bad = Q.copy()
    bad[5] += 100.0  # a corrupted table entry...
    W = normalised_weights(Q)
    W[5] = 0.0  # ...that the user weights out
    lags = default_lags(3, 1.0)
    clean = fit_minimum_state(K, Q, 3, lags, W)
    weighted = fit_minimum_state(K, bad, 3, lags, W)
    assert np.allclose(weighted.evaluate(K), clean.evaluate(K), atol=1e-8 * np.abs(Q).max())


def test_stored_fit_is_used_and_a_stale_one_refused(tmp_path):
    for suffix in (".yaml", ".npz", ".rfa.npz"):
        shutil.copy(CASES / f"ase{suffix}", tmp_path / f"ase{suffix}")
    case = load_case(tmp_path / "ase.yaml")
    notes = []
    stored = load_or_fit(case, notes.append)
    assert notes == []  # the stored fit was used, silently and correctly
    fresh = fit_case(case)
    # The same fit again, not bit for bit: the fit's iterations sum in a BLAS-dependent order (seen: 3e-15 of the
    # largest entry on two CPUs); 1e-12 relative is far below any change of the tables, which the stale check uses.
    for a, b in ((stored.D, fresh.D), (stored.E, fresh.E)):
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a))
    # Change the tables: the stored fit no longer matches.
    with np.load(tmp_path / "ase.npz") as d:
        arrays = {k: d[k] for k in d.files}
    arrays["Qs"] = arrays["Qs"] * 1.01
    np.savez(tmp_path / "ase.npz", **arrays)
    with pytest.raises(CaseError, match="rerun `omase fit`"):
        load_or_fit(load_case(tmp_path / "ase.yaml"), notes.append)
    # Without a stored fit the analysis fits in memory and says so.
    (tmp_path / "ase.rfa.npz").unlink()
    rfa = load_or_fit(load_case(tmp_path / "ase.yaml"), notes.append)
    assert len(notes) == 1 and "no stored RFA fit" in notes[0]
    save_fit(load_case(tmp_path / "ase.yaml"), rfa)
    assert (tmp_path / "ase.rfa.npz").is_file()


def test_error_per_term_reported(generator):
    """A manual fit as the case fixes it (4 lags, exact at k = 0.25) reports its error per term."""
    case = generator.karpel3()
    case.rfa = {"method": "minimum-state", "auto": False, "n_lags": 4, "exact_k": [0.25]}
    fit = fit_case(case)
    assert fit.error.shape == (3, 3)
    assert np.all(fit.error >= 0) and fit.error.max() < 0.05


@pytest.mark.parametrize("name", ["afw_like_structure", "afw_like"])
def test_arrow_solve_is_the_full_least_squares_solve(monkeypatch, name):
    """The minimum-state steps' arrow-structured solve against the full constrained least-squares solve (the
    reference, forced by raising ARROW_ROWS): the AFW-like structure case (20 rows, 24 columns) and the six-mode
    case (6 rows, 10 columns), the rigid roll column's slope constrained, 30 iterations. Seen: 1e-12 relative in
    every matrix after 200 iterations (20 rows), 5e-12 (6 rows)."""
    from omase import rfa as rfa_mod
    from omase.case import load_case
    from omase.statespace import case_gaf
    from omase_test_support import ROOT

    case = load_case(ROOT / "cases" / "afw_like" / f"{name}.yaml")
    assert case.n >= rfa_mod.ARROW_ROWS  # the arrow solve serves this case
    Q = np.concatenate([case.Qs, case.Qc], axis=2)
    rigid = np.r_[np.max(np.abs(case.Ks), axis=0) == 0.0, np.zeros(case.nc, bool)]
    slope = np.imag(case_gaf(case).dk(0.0))
    args = (case.k, Q, case.n, rfa_mod.default_lags(5, 1.0), rfa_mod.normalised_weights(Q))
    kw = dict(max_iter=30, slope=slope, slope_columns=rigid)
    fast = rfa_mod.fit_minimum_state(*args, **kw)
    monkeypatch.setattr(rfa_mod, "ARROW_ROWS", 10**6)
    full = rfa_mod.fit_minimum_state(*args, **kw)
    for name in ("A1", "A2", "D", "E"):
        a, b = getattr(full, name), getattr(fast, name)
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(a)), name
