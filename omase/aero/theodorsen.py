"""Theodorsen unsteady aerodynamics of a typical section (plunge, pitch, trailing-edge flap).

Generalized coordinates are ``h/b`` (plunge, positive down), ``alpha`` (pitch, nose up, about the
elastic axis) and ``beta`` (flap, trailing edge down, about the hinge). The matrices follow the
omase sign convention (docs/conventions.md): the aerodynamic generalized force is ``-q Q(ik) xi``, so
``Q`` sits on the left-hand side of the equation of motion (the paper's Eq. 1).

Geometry in semichords ``b`` from mid-chord: ``a`` elastic axis, ``c`` flap hinge
(Theodorsen, NACA Report 496, with the functions T1..T14).
"""

from __future__ import annotations

import numpy as np
from scipy.special import hankel2


def theodorsen_function(k: np.ndarray | float) -> np.ndarray:
    """Theodorsen's circulation function C(k) = H1(k) / (H1(k) + i H0(k)), Hankel of the 2nd kind.

    C(0) = 1 is returned for k = 0 (the limit).
    """
    k = np.atleast_1d(np.asarray(k, dtype=float))
    out = np.ones(k.shape, dtype=complex)
    nz = k > 0
    h1 = hankel2(1, k[nz])
    h0 = hankel2(0, k[nz])
    out[nz] = h1 / (h1 + 1j * h0)
    return out


def t_functions(a: float, c: float) -> dict[str, float]:
    """Theodorsen's geometric functions T1..T14 for elastic axis ``a`` and hinge ``c``."""
    s = np.sqrt(1.0 - c * c)
    ac = np.arccos(c)
    t = {}
    t[1] = -(2.0 + c * c) / 3.0 * s + c * ac
    t[2] = c * (1.0 - c * c) - (1.0 + c * c) * s * ac + c * ac * ac
    t[3] = (
        -(1.0 / 8.0 + c * c) * ac * ac
        + 0.25 * c * s * ac * (7.0 + 2.0 * c * c)
        - (1.0 / 8.0) * (1.0 - c * c) * (5.0 * c * c + 4.0)
    )
    t[4] = -ac + c * s
    t[5] = -(1.0 - c * c) - ac * ac + 2.0 * c * s * ac
    t[6] = t[2]
    t[7] = -(1.0 / 8.0 + c * c) * ac + (1.0 / 8.0) * c * s * (7.0 + 2.0 * c * c)
    t[8] = -(1.0 / 3.0) * s * (2.0 * c * c + 1.0) + c * ac
    t[9] = 0.5 * ((1.0 / 3.0) * s**3 + a * t[4])
    t[10] = s + ac
    t[11] = ac * (1.0 - 2.0 * c) + s * (2.0 - c)
    t[12] = s * (2.0 + c) - ac * (2.0 * c + 1.0)
    t[13] = 0.5 * (-t[7] - (c - a) * t[1])
    t[14] = 1.0 / 16.0 + 0.5 * a * c
    return {f"T{i}": float(v) for i, v in t.items()}


def section_matrices(a: float, c: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Polynomial and circulatory parts of the section's aerodynamic matrix, per ``b**2``.

    ``Q(s_bar) / b**2 = P0 + P1 s_bar + P2 s_bar**2 + C(k) r w(s_bar)^T`` with
    ``w(s_bar) = w0 + w1 s_bar`` the 3/4-chord downwash (per V) and ``r`` the circulatory load
    distribution. Returned as ``(P, r, w, names)`` with ``P`` of shape (3, m, m), ``w`` (2, m);
    ``m`` is 2 (h/b, alpha) when ``c`` is None, else 3 (with the flap).
    """
    with_flap = c is not None
    m = 3 if with_flap else 2
    T = t_functions(a, c if with_flap else 1.0 - 1e-12)
    P = np.zeros((3, m, m))
    # Non-circulatory lift (rows are generalized forces on h/b, alpha, beta, sign: -f/q).
    # h/b row: -P*b/q with P = -L; L_nc/q = 2 pi b [s^2 h/b + s alpha - a s^2 alpha - T4/pi s beta - T1/pi s^2 beta]
    P[2, 0, 0] = 2 * np.pi
    P[1, 0, 1] = 2 * np.pi
    P[2, 0, 1] = -2 * np.pi * a
    # alpha row: -M_alpha/q, M_nc/q = 2 pi b^2 [a s^2 h - (1/2 - a) s alpha - (1/8 + a^2) s^2 alpha] - 2 b^2 [...] beta
    P[2, 1, 0] = -2 * np.pi * a
    P[1, 1, 1] = 2 * np.pi * (0.5 - a)
    P[2, 1, 1] = 2 * np.pi * (1.0 / 8.0 + a * a)
    r = np.zeros(m)
    w = np.zeros((2, m))
    r[0] = 4 * np.pi
    r[1] = -4 * np.pi * (a + 0.5)
    # 3/4-chord downwash per V: s h/b + alpha + (1/2 - a) s alpha + T10/pi beta + T11/(2 pi) s beta
    w[1, 0] = 1.0
    w[0, 1] = 1.0
    w[1, 1] = 0.5 - a
    if with_flap:
        T1, T3, T4, T5, T7, T8, T9, T10, T11, T12, T13 = (T[f"T{i}"] for i in (1, 3, 4, 5, 7, 8, 9, 10, 11, 12, 13))
        P[1, 0, 2] = -2 * T4
        P[2, 0, 2] = -2 * T1
        P[0, 1, 2] = 2 * (T4 + T10)
        P[1, 1, 2] = 2 * (T1 - T8 - (c - a) * T4 + 0.5 * T11)
        P[2, 1, 2] = -2 * (T7 + (c - a) * T1)
        # beta row: -T_beta/q = 2 b^2 [(-2T9 - T1 + T4 (a - 1/2)) s alpha + 2 T13 s^2 alpha
        #   + (T5 - T4 T10)/pi beta - T4 T11/(2 pi) s beta - T3/pi s^2 beta - T1 s^2 h/b] + 2 b^2 T12 C w
        P[2, 2, 0] = -2 * T1
        P[1, 2, 1] = 2 * (-2 * T9 - T1 + T4 * (a - 0.5))
        P[2, 2, 1] = 4 * T13
        P[0, 2, 2] = 2 * (T5 - T4 * T10) / np.pi
        P[1, 2, 2] = -T4 * T11 / np.pi
        P[2, 2, 2] = -2 * T3 / np.pi
        r[2] = 2 * T12
        w[0, 2] = T10 / np.pi
        w[1, 2] = T11 / (2 * np.pi)
    return P, r, w, ["h/b", "alpha", "beta"][:m]


def section_gaf(k: np.ndarray, b: float, a: float, c: float | None = None) -> np.ndarray:
    """Exact Theodorsen generalized aerodynamic matrices ``Q(ik)`` of shape (nk, m, m).

    Parameters
    ----------
    k : reduced frequencies ``omega b / V``.
    b : semichord (the generalized coordinate ``h/b`` makes every entry scale with ``b**2``).
    a, c : elastic axis and flap hinge in semichords from mid-chord; ``c=None`` for 2 DOF.
    """
    k = np.atleast_1d(np.asarray(k, dtype=float))
    P, r, w, _ = section_matrices(a, c)
    s = 1j * k[:, None, None]
    Ck = theodorsen_function(k)[:, None, None]
    Q = P[0] + P[1] * s + P[2] * s * s + Ck * np.einsum("i,kj->kij", r, w[0] + w[1] * s[:, 0])
    return b * b * Q
