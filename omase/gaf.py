"""The tabulated generalized aerodynamic forces ``Q(ik)`` as a function of k: a cubic spline of the tables (or an
analytic function), with its first and second k-derivatives. The data the exact frequency-domain solution
(:mod:`omase.stability.frequency_domain`) and the verification of every state-space answer read, and the
``gaf`` an :class:`omase.statespace.ASEModel` carries."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline


class GAF:
    """``Q(ik)`` (n, n + nc) as a function of k with ``dQ/dk`` and ``d2Q/dk2``: a cubic spline in k of the
    tabulated matrices (real and imaginary parts, scipy's not-a-knot end conditions), or an analytic
    function with finite-difference derivatives. ``k_max`` is the top of the range where Q is known."""

    def __init__(self, k: np.ndarray | None = None, Q: np.ndarray | None = None, fun=None, k_max: float | None = None):
        if fun is not None:
            self._fun = fun
            self.k_max = float(np.inf if k_max is None else k_max)
            self.tabulated = False
            return
        k = np.asarray(k, float)
        self.k_table = k
        self.k_max = float(k[-1])
        self.tabulated = True
        # One complex spline: the same interpolant as splines of the real and imaginary parts (the spline is
        # linear in the data), at half the cost per evaluation.
        spline = CubicSpline(k, np.asarray(Q, complex), axis=0)
        self._splines = [spline.derivative(d) if d else spline for d in (0, 1, 2)]

    def _eval(self, k: float, order: int) -> np.ndarray:
        if not self.tabulated:
            if order == 0:
                return np.asarray(self._fun(k), complex)
            h = 1e-5 * max(abs(k), 1e-2)
            lo = max(k - h, 0.0)
            if order == 1:
                return (np.asarray(self._fun(k + h)) - np.asarray(self._fun(lo))) / (k + h - lo)
            return (np.asarray(self._fun(k + h)) - 2 * np.asarray(self._fun(k)) + np.asarray(self._fun(k - h))) / h**2
        return self._splines[order](k)

    def __call__(self, k: float) -> np.ndarray:
        return self._eval(k, 0)

    def many(self, k: np.ndarray, order: int = 0) -> np.ndarray:
        """``Q`` (or its ``order``-th k-derivative) at every k of an array: (m, n, n + nc)."""
        if self.tabulated:
            return self._splines[order](np.asarray(k, float))
        return np.array([self._eval(float(x), order) for x in k])

    def dk(self, k: float) -> np.ndarray:
        return self._eval(k, 1)

    def dk2(self, k: float) -> np.ndarray:
        return self._eval(k, 2)


def tabulated_gaf(k: np.ndarray, Q: np.ndarray) -> GAF:
    """Cubic-spline interpolation of tabulated ``Q(ik)`` in k (real and imaginary parts)."""
    return GAF(k, Q)
