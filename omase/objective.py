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


FLOOR = 1e-3  # J is defined for positive margins only; at or below this floor it is held at its (large) value


def objective(FM: float, gm: np.ndarray, ks_rho: float | None = None, fm_weight: float = 0.1) -> tuple:
    """``J = 0.1/FM + 1/GM_m`` (Eq. 42) and ``(dJ/dFM, dJ/dgm)`` (Eq. 43 before the chain rule).

    ``fm_weight`` replaces the paper's 0.1 (0: J = 1/GM_m, for a flutter requirement posed as a constraint).

    Eq. 42 needs a design stable at q_d (FM > 0, GM_m > 0); a negative FM would otherwise make J negative
    and reward instability. Margins below ``FLOOR`` are held at it (J = 100 + ... or ... + 1000, zero slope),
    so a line search that steps into an unstable design sees a large J and backs off.
    """
    gm_m, dgm = smallest(gm, ks_rho)
    fm_ok, gm_ok = np.real(FM) > FLOOR, np.real(gm_m) > FLOOR
    fm = FM if fm_ok else FLOOR
    g = gm_m if gm_ok else FLOOR
    J = fm_weight / fm + 1.0 / g
    return J, (-fm_weight / fm**2 if fm_ok else 0.0), (-dgm / g**2 if gm_ok else 0.0 * dgm)
