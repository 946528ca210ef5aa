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


FM_KNEE, GM_KNEE = 0.05, 0.5  # below these (FM, GM_m in dB) each term of J continues along its tangent


def _reciprocal(m, knee: float):
    """``1/m`` above ``knee``, its tangent line below: continuous, decreasing everywhere, slope ``-1/knee^2`` at and
    below the knee, so an unstable design (m <= 0) gets a finite value and a gradient back to stability."""
    if np.real(m) >= knee:
        return 1.0 / m, -1.0 / m**2
    return 1.0 / knee - (m - knee) / knee**2, -1.0 / knee**2


def objective(FM: float, gm: np.ndarray, ks_rho: float | None = None, fm_weight: float = 0.1) -> tuple:
    """``J = 0.1/FM + 1/GM_m`` (Eq. 42) and ``(dJ/dFM, dJ/dgm)`` (Eq. 43 before the chain rule).

    ``fm_weight`` replaces the paper's 0.1 (0: J = 1/GM_m, for a flutter requirement posed as a constraint).

    Eq. 42 is the paper's for a design stable at q_d (FM > 0, GM_m > 0). Below ``FM_KNEE`` and ``GM_KNEE`` dB each
    reciprocal continues along its tangent, so J stays continuous and decreasing in every margin: an unstable
    design (a negative FM, a negative signed gain margin) has a larger J than any stable one near it and a
    gradient that points back to stability; J never rewards instability and never freezes.
    """
    gm_m, dgm = smallest(gm, ks_rho)
    jf, dfm = _reciprocal(FM, FM_KNEE)
    jg, dgg = _reciprocal(gm_m, GM_KNEE)
    return fm_weight * jf + jg, fm_weight * dfm, dgg * dgm
