"""The paper's design objective J = 0.1/FM + 1/GM_m (Eq. 42-43), with GM_m the smallest gain margin."""

from __future__ import annotations

import numpy as np


def smallest(values: np.ndarray, ks_rho: float | None = None) -> tuple:
    """``min(values)`` with its derivative (the active entry), or a KS lower bound when ``ks_rho``
    is given: ``-1/rho log sum exp(-rho v)`` (smooth, never above the minimum)."""
    v = np.asarray(values)  # complex inputs pass through (complex-step checks)
    if ks_rho is None:
        i = int(np.argmin(v.real))
        d = np.zeros(v.shape)
        d[i] = 1.0
        return v[i], d
    m = v.real.min()
    w = np.exp(-ks_rho * (v - m))
    return m - np.log(w.sum()) / ks_rho, w / w.sum()


def objective(FM: float, gm: np.ndarray, ks_rho: float | None = None) -> tuple:
    """``J = 0.1/FM + 1/GM_m`` (Eq. 42) and ``(dJ/dFM, dJ/dgm)`` (Eq. 43 before the chain rule)."""
    gm_m, dgm = smallest(gm, ks_rho)
    J = 0.1 / FM + 1.0 / gm_m
    return J, -0.1 / FM**2, -dgm / gm_m**2
