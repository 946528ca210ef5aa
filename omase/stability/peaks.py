"""The numerics the disk margins share with their exact frequency-domain check: the peak of a function over a
frequency range (a log grid with seeds, each hump refined by a bounded 1-D search), and the D-scaled upper bound of
the structured singular value mu (Perron scaling, in closed form for two loops, a Nelder-Mead search for more).
Used by :mod:`omase.stability.disk` (state space) and :mod:`omase.stability.frequency_domain` (tabulated Q)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize, minimize_scalar

N_GRID = 600
NM_OPTIONS = {"xatol": 1e-10, "fatol": 1e-14, "maxiter": 4000}  # the D-scaling search of three loops or more
N_HUMPS = 12  # grid maxima refined by the peak search (distinct resonances, not one resonance's ripples)


def peak(fun, lo: float, hi: float, fine=None, n_candidates: int = 3, seeds=()) -> tuple[float, float]:
    """The largest value of ``fine(omega)`` (default ``fun``) on ``[lo, hi]``.

    ``fun`` (a cheap upper estimate, or the function itself) is sampled on a log grid that also holds the
    ``seeds`` (frequencies where a sharp peak is expected: lightly damped roots, a state-space peak) and their
    +-1 % neighbours. Each of the ``N_HUMPS`` highest grid maxima, and the grid maximum nearest each seed, is
    refined by a bounded 1-D search of ``fun`` between its grid neighbours, so a narrow resonance that the grid
    straddles is measured at its top and is not crowded out by the ripples of a broader one; ``fine`` is then
    refined around the ``n_candidates`` highest of them."""
    fine = fun if fine is None else fine
    seeds = np.asarray([x for x in np.ravel(seeds) if lo < x < hi], float)
    w = np.geomspace(lo, hi, N_GRID)
    if seeds.size:
        w = np.unique(np.concatenate([w, seeds, 0.99 * seeds, 1.01 * seeds]))
        w = w[(w >= lo) & (w <= hi)]
    v = np.array([fun(x) for x in w])
    maxima = np.array(
        [k for k in range(w.size) if (k == 0 or v[k] >= v[k - 1]) and (k == w.size - 1 or v[k] > v[k + 1])]
    )
    chosen = set(sorted(maxima, key=lambda k: -v[k])[:N_HUMPS])
    chosen |= {int(maxima[np.argmin(np.abs(np.log(w[maxima] / x)))]) for x in seeds}

    def refine(f, k, start):
        a, b = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
        best = start
        if b > a:
            r = minimize_scalar(lambda x: -f(x), bounds=(a, b), method="bounded", options={"xatol": 1e-10 * b})
            if -r.fun > best[1]:
                best = (float(r.x), float(-r.fun))
        return best

    humps = sorted(((refine(fun, k, (float(w[k]), float(v[k]))), k) for k in chosen), key=lambda h: -h[0][1])
    if fine is fun:
        return humps[0][0]
    best = (humps[0][0][0], -np.inf)
    for (wk, _), k in humps[:n_candidates]:
        for x in (wk, float(w[k])):
            val = float(fine(x))
            if val > best[1]:
                best = (x, val)
        best = max(best, refine(fine, k, best), key=lambda h: h[1])
    return best


def _perron_scaling(X: np.ndarray) -> np.ndarray:
    """``D = diag(sqrt(w_i / v_i))`` from the left and right Perron vectors ``w, v`` of ``|X|``; for two loops
    ``(1, sqrt(|x_12| / |x_21|))``, the same scaling in closed form (``v_2 / v_1 = (rho - a) / b`` and
    ``w_2 / w_1 = (rho - a) / c`` for ``|X| = [[a, b], [c, d]]``)."""
    A = np.abs(X) + 1e-300
    if A.shape[0] == 2:
        return np.array([1.0, np.sqrt(A[0, 1] / A[1, 0])])
    ev, V = np.linalg.eig(A)
    pv = np.abs(V[:, np.argmax(np.abs(ev))])
    evt, Vt = np.linalg.eig(A.T)
    pw = np.abs(Vt[:, np.argmax(np.abs(evt))])
    return np.sqrt(np.maximum(pw, 1e-300) / np.maximum(pv, 1e-300))


def _smax2(Y: np.ndarray) -> float:
    """The largest singular value of a 2 x 2 matrix: ``sigma^2 = (f + sqrt(f^2 - 4 |det Y|^2)) / 2``, f = ||Y||_F^2."""
    f = float(np.sum(Y.real**2 + Y.imag**2))
    det = abs(Y[0, 0] * Y[1, 1] - Y[0, 1] * Y[1, 0])
    return float(np.sqrt(0.5 * (f + np.sqrt(max(f * f - 4.0 * det * det, 0.0)))))


def perron_bound(X: np.ndarray) -> float:
    """``sigma_max(D X D^-1)`` with the Perron scaling of ``|X|``: an upper bound of the optimised bound (equal to it
    for two loops, see :func:`mu_upper`)."""
    d = _perron_scaling(X)
    Y = (d[:, None] * X) / d[None, :]
    if X.shape[0] == 2:
        return _smax2(Y)
    return float(np.linalg.svd(Y, compute_uv=False)[0])


def mu_upper(X: np.ndarray, D0: np.ndarray | None = None) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """``min_D sigma_max(D X D^-1)`` over positive diagonal D (scalar complex blocks): the bound, D and the top
    singular vectors ``u, v`` of ``D X D^-1``. Starts from the Perron scaling of ``|X|`` (or ``D0``).

    For two loops the minimum is the Perron scaling itself, no search: with ``D = diag(1, e^t)`` the determinant of
    ``D X D^-1`` does not depend on t, and ``sigma_max^2 = (f + sqrt(f^2 - 4 |det|^2)) / 2`` grows with
    ``f = ||D X D^-1||_F^2 = |x_11|^2 + |x_22|^2 + |x_12|^2 e^-2t + |x_21|^2 e^2t``, least where
    ``e^2t = |x_12| / |x_21|``."""
    n = X.shape[0]
    if n == 1:
        return float(abs(X[0, 0])), np.ones(1), np.ones(1, complex), np.ones(1, complex) * np.sign(X[0, 0])
    if n == 2:
        d = _perron_scaling(X)
    else:

        def smax(t):
            d = np.exp(np.concatenate([[0.0], t]))
            return np.linalg.svd((d[:, None] * X) / d[None, :], compute_uv=False)[0]

        d0 = _perron_scaling(X) if D0 is None else np.asarray(D0, float)
        r = minimize(smax, np.log(d0[1:] / d0[0]), method="Nelder-Mead", options=NM_OPTIONS)
        d = np.exp(np.concatenate([[0.0], r.x]))
    U, sv, Vh = np.linalg.svd((d[:, None] * X) / d[None, :])
    return float(sv[0]), d, U[:, 0], Vh[0].conj()


__all__ = ["N_GRID", "NM_OPTIONS", "mu_upper", "peak", "perron_bound"]
