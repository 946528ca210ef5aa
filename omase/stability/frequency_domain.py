"""Exact frequency-domain flutter and margins from Q(ik) itself (no rational approximation).

On the stability boundary ``s = i omega`` and the aerodynamic matrices are exactly the tabulated
(or analytic) ``Q(ik)``, ``k = omega b / V``. With actuators ``T(s)``, sensors ``C(s)`` and gains
``G`` the closed-loop frequency-domain matrix (Eq. 1 with ``delta = T(s) G C(s) xi``) is::

    Z(i omega, q) = Z0(omega) + q Z1(omega)
    Z0 = -omega^2 Ms + i omega Bs + Ks - omega^2 Mc T G C,   Z1 = Qs + Qc T G C.

Flutter at fixed V: the lowest real positive q with ``det Z = 0``, i.e. a real eigenvalue of the
pencil ``(Z0, -Z1)`` at some omega. Margins break the loop at ``G_ij``: ``Z = Za + g u v^T``
(rank one), singular when ``g = -1 / (v^T Za^-1 u)``, which gives the critical gains and phases
along omega exactly. These are the references that the state-space results are tested against.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from ..case import Actuator, Sensor

QFunction = Callable[[float], np.ndarray]  # k -> (n, n + nc) complex


def tabulated_gaf(k: np.ndarray, Q: np.ndarray) -> QFunction:
    """Cubic-spline interpolation of tabulated ``Q(ik)`` in k (real and imaginary parts)."""
    re = CubicSpline(k, Q.real, axis=0)
    im = CubicSpline(k, Q.imag, axis=0)
    return lambda kk: re(kk) + 1j * im(kk)


@dataclass
class FDSystem:
    """Frequency-domain ASE system: structure, analytic/tabulated aerodynamics and control loop."""

    Ms: np.ndarray
    Ks: np.ndarray
    Bs: np.ndarray
    Mc: np.ndarray
    Q: QFunction
    b: float
    V: float
    actuators: list[Actuator]
    surface_of: list[int]
    sensors: list[Sensor]
    G: np.ndarray

    @property
    def n(self) -> int:
        return self.Ms.shape[0]

    def T(self, s: complex) -> np.ndarray:
        """(nc, na): surface deflections per actuator command (Eq. 6 transfer functions)."""
        nc = self.Mc.shape[1]
        out = np.zeros((nc, len(self.actuators)), complex)
        for i, a in enumerate(self.actuators):
            out[self.surface_of[i], i] = (
                a.a * a.omega**2 / ((s + a.a) * (s * s + 2 * a.zeta * a.omega * s + a.omega**2))
            )
        return out

    def C(self, s: complex) -> np.ndarray:
        """(ns, n): sensor readings per generalized coordinate (Eq. 8)."""
        return np.array([sen.modal * (s if sen.kind == "rate" else s * s) for sen in self.sensors])

    def parts(self, omega: float, G: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(Z0, Z1)`` at ``s = i omega``."""
        G = self.G if G is None else G
        s = 1j * omega
        n = self.n
        Qk = self.Q(omega * self.b / self.V)
        Qs, Qc = Qk[:, :n], Qk[:, n:]
        Z0 = -(omega**2) * self.Ms + s * self.Bs + self.Ks
        Z1 = Qs.astype(complex)
        if G.size:
            loop = self.T(s) @ G @ self.C(s)  # (nc, n)
            Z0 = Z0 - omega**2 * self.Mc @ loop
            Z1 = Z1 + Qc @ loop
        return Z0, Z1


def flutter_boundary(
    sys: FDSystem, omega_max: float, n_omega: int = 4000, q_max: float = np.inf
) -> list[tuple[float, float]]:
    """All real positive q (with omega) at which ``det Z(i omega, q) = 0``, sorted by q.

    For each omega the pencil ``Z0 xi = -q Z1 xi`` gives q; a boundary point is where one of
    them turns real (imaginary part through zero), refined by Brent's method.
    """
    omegas = np.linspace(omega_max / n_omega, omega_max, n_omega)

    def qs(w):
        Z0, Z1 = sys.parts(w)
        return sla.eigvals(Z0, -Z1)

    prev = qs(omegas[0])
    out = []
    for w0, w1 in zip(omegas[:-1], omegas[1:]):
        cur = qs(w1)
        # Match each previous root to its nearest current root.
        for a in prev:
            if not np.isfinite(a):
                continue
            j = int(np.argmin(np.abs(cur - a)))
            bq = cur[j]
            if a.real > 0 and np.sign(a.imag) != np.sign(bq.imag):

                def f(w, a=a):
                    r = qs(w)
                    return r[np.argmin(np.abs(r - a))].imag

                try:
                    wf = brentq(f, w0, w1, xtol=1e-14, rtol=1e-14)
                except ValueError:
                    continue
                r = qs(wf)
                qf = r[np.argmin(np.abs(r - a))]
                if qf.real > 0 and abs(qf.imag) < 1e-6 * abs(qf) and qf.real <= q_max:
                    out.append((float(qf.real), float(wf)))
        prev = cur
    return sorted(out)


def _loop_function(sys: FDSystem, q: float, i: int, j: int, omega: float) -> complex:
    """``g_c(omega) = -1 / (v^T Za^-1 u)``: the value of G_ij that puts a root at i omega."""
    G0 = np.array(sys.G, float, copy=True)
    G0[i, j] = 0.0
    Z0, Z1 = sys.parts(omega, G0)
    Za = Z0 + q * Z1
    s = 1j * omega
    n = sys.n
    Qc = sys.Q(omega * sys.b / sys.V)[:, n:]
    u = (-(omega**2) * sys.Mc + q * Qc) @ sys.T(s)[:, i]
    v = sys.C(s)[j]
    return -1.0 / (v @ np.linalg.solve(Za, u))


def margins_exact(
    sys: FDSystem, q: float, i: int, j: int, omega_max: float, n_omega: int = 20000, gain_range: float = 100.0
) -> dict[str, tuple[float, float] | None]:
    """Exact gain and phase margins (value, omega) of the loop through ``G_ij`` at dynamic pressure q.

    GM+ is the smallest ``kappa > 1`` with ``kappa G_n = g_c(omega)`` real, GM- the largest
    ``kappa < 1``; PM+ / PM- the smallest rotations ``theta < 0`` / ``theta > 0`` with
    ``|g_c| = |G_n|`` (``PM = -theta`` in degrees). Only omega > 0 (upper half-plane roots).
    """
    Gn = sys.G[i, j]
    omegas = np.linspace(omega_max / n_omega, omega_max, n_omega)
    r = np.array([_loop_function(sys, q, i, j, w) for w in omegas]) / Gn

    def refine(fun, w0, w1):
        return brentq(fun, w0, w1, xtol=1e-13, rtol=1e-14)

    gm_pos = gm_neg = pm_pos = pm_neg = None
    for w0, w1, r0, r1 in zip(omegas[:-1], omegas[1:], r[:-1], r[1:]):
        if np.sign(r0.imag) != np.sign(r1.imag):
            w = refine(lambda x: (_loop_function(sys, q, i, j, x) / Gn).imag, w0, w1)
            kappa = (_loop_function(sys, q, i, j, w) / Gn).real
            if kappa > 0:
                db = 20 * np.log10(kappa)
                if 1 < kappa <= gain_range and (gm_pos is None or db < gm_pos[0]):
                    gm_pos = (db, w)
                if 1 / gain_range <= kappa < 1 and (gm_neg is None or db > gm_neg[0]):
                    gm_neg = (db, w)
        if np.sign(abs(r0) - 1) != np.sign(abs(r1) - 1):
            w = refine(lambda x: abs(_loop_function(sys, q, i, j, x) / Gn) - 1.0, w0, w1)
            theta = np.angle(_loop_function(sys, q, i, j, w) / Gn)
            pm = -np.degrees(theta)
            if theta < 0 and (pm_pos is None or pm < pm_pos[0]):
                pm_pos = (pm, w)
            if theta > 0 and (pm_neg is None or pm > pm_neg[0]):
                pm_neg = (pm, w)
    return {"gm_pos": gm_pos, "gm_neg": gm_neg, "pm_pos": pm_pos, "pm_neg": pm_neg}


def matched_flutter_exact(
    Ms: np.ndarray,
    Ks: np.ndarray,
    Q: QFunction,
    b: float,
    density: float,
    k_lo: float,
    k_hi: float,
    Bs: np.ndarray | None = None,
    n_k: int = 1500,
) -> list[tuple[float, float, float]]:
    """Open-loop matched-point flutter from Q(ik) without rational approximation: (V, omega, k),
    sorted by V, where ``det(-omega^2 Ms + Ks + rho V^2/2 Q(k)) = 0`` with ``omega = k V / b``.

    For each k the pencil ``Ks x = V^2 ((k/b)^2 Ms - rho/2 Q(k)) x`` gives V^2; a flutter point is
    where one of them turns real and positive (the k method's g = 0 points; exact on the axis).
    Roots that are real for every k (modes the aerodynamics do not reach) are not crossings.
    Undamped structure only (viscous damping would make the problem nonlinear in V).
    """
    if Bs is not None and np.any(Bs):
        raise ValueError("matched_flutter_exact handles an undamped structure only")

    def lam(k):
        return sla.eigvals(Ks.astype(complex), (k * k / (b * b)) * Ms - 0.5 * density * Q(k))

    ks = np.linspace(k_lo, k_hi, n_k)
    prev = lam(ks[0])
    out = []
    for k0, k1 in zip(ks[:-1], ks[1:]):
        cur = lam(k1)
        for a in prev:
            if not np.isfinite(a) or a.real <= 0:
                continue
            bq = cur[np.argmin(np.abs(cur - a))]
            significant = min(abs(a.imag) / abs(a), abs(bq.imag) / max(abs(bq), 1e-300)) > 1e-9
            if bq.real > 0 and significant and np.sign(a.imag) != np.sign(bq.imag):

                def f(kk, a=a):
                    r = lam(kk)
                    return r[np.argmin(np.abs(r - a))].imag

                try:
                    kf = brentq(f, k0, k1, xtol=1e-13)
                except ValueError:
                    continue
                r = lam(kf)
                V2 = r[np.argmin(np.abs(r - a))]
                if abs(V2.imag) < 1e-6 * abs(V2):
                    V = float(np.sqrt(V2.real))
                    out.append((V, kf * V / b, float(kf)))
        prev = cur
    return sorted(out)
