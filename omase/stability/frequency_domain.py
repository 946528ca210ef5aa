"""Exact frequency-domain flutter, divergence and margins from Q(ik) itself (no rational approximation).

These are the references every state-space answer is checked against (:mod:`omase.verification`).
On the stability boundary ``p = i omega`` the aerodynamic matrices are exactly the tabulated (cubic
spline in k) or analytic ``Q(ik)``, ``k = omega b / V``. With actuators ``T(p)``, sensors ``C(p)``
and gains ``G`` (``delta = T(p) G C(p) xi``, positive feedback, Eq. 9) Eq. 1 on the axis reads::

    Z(i omega, q) xi = 0,   Z = Z0(omega) + q Z1(omega)
    Z0 = -omega^2 Ms + i omega Bs + Ks - omega^2 Mc L,   Z1 = Qs + Qc L,   L = T G C.

- Flutter at fixed V: the real positive q with ``det Z = 0``, i.e. real eigenvalues q of the pencil
  ``-Z0 xi = q Z1 xi``, tracked along omega (:func:`exact_flutter`). The sweep machinery of
  :mod:`.eigen` follows the roots ``nu = 1 / (q + q_ref)`` (a Moebius map: modes without
  aerodynamics give ``nu = 0`` instead of an infinite q) and refines each sign change of
  ``Im q`` by Newton with the analytic omega-derivative.
- Matched point at a density: for each k, ``s = i k V / b`` and ``q = rho V^2 / 2`` make Eq. 1 with
  the actuator states a quadratic eigenvalue problem in V; real positive V are boundary points
  (:func:`exact_matched`), tracked along k.
- Real roots through the origin (divergence, and the reversal of a rate loop on a free-rolling wing)
  at ``p = 0``: ``det Z(0, q) = 0`` after dividing the columns of the neutral rigid-body modes (no
  stiffness, no steady aerodynamics) by p, so their rate terms (aerodynamic damping, rate feedback)
  remain.
- Direction of every crossing from ``dp/dq = -(y^H Z_q x)/(y^H Z_p x)`` with the null vectors of Z,
  where ``dQ/ds_bar = -i dQ/dk`` (Q is analytic: the derivative along the axis gives it).
- Margins break the loop at ``G_ij``: ``Z = Za + g u v^T`` is singular for ``g = -1 / (v^T Za^-1 u)``,
  which gives the critical gains and phases along omega exactly (:func:`exact_margins`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq

from ..case import Actuator, Sensor
from ..control_law import stacked
from ..gaf import GAF, tabulated_gaf
from ..statespace import actuator_coefficients
from .eigen import find_crossings, sweep
from .flutter import Q_START
from .instability import LowestInstability
from .peaks import mu_upper, peak, perron_bound

DB = 20.0 / np.log(10.0)
DEG = 180.0 / np.pi
GAIN_RANGE = 100.0  # the state-space search range of the gain margins (omase.stability.margins)


def actuator_response(a: Actuator, s):
    """``T(s) = a omega^2 / ((s + a)(s^2 + 2 zeta omega s + omega^2))`` (Eq. 6) and ``dT/ds``, at one s or an array."""
    den2 = s * s + 2 * a.zeta * a.omega * s + a.omega**2
    t = a.a * a.omega**2 / ((s + a.a) * den2)
    return t, -t * (1.0 / (s + a.a) + (2 * s + 2 * a.zeta * a.omega) / den2)


@dataclass
class ExactCrossing:
    """A boundary point of the exact solution: a root on the imaginary axis at ``omega`` (0: a real root
    through the origin) for dynamic pressure ``q`` (and airspeed ``V`` on a matched-point sweep);
    ``direction`` 'unstable' when the root moves to the right half-plane as q (or V) grows."""

    q: float
    omega: float
    direction: str
    V: float
    k: float

    def to_json(self) -> dict:
        return {"q": self.q, "omega": self.omega, "direction": self.direction}


@dataclass
class FDSystem:
    """Frequency-domain ASE system: structure, tabulated/analytic aerodynamics and the control loop.

    ``Q`` is a :class:`GAF` (or a callable ``k -> (n, n + nc)``, wrapped in one); ``surface_of`` maps
    actuator i to its column of ``Mc`` / ``Qc``.
    """

    Ms: np.ndarray
    Ks: np.ndarray
    Bs: np.ndarray
    Mc: np.ndarray
    Q: GAF
    b: float
    V: float
    actuators: list[Actuator]
    surface_of: list[int]
    sensors: list[Sensor]
    G: np.ndarray
    neutral: np.ndarray = field(default=None)  # rigid-body modes with no stiffness and no steady aerodynamics
    law: object = None  # filter chains on loops of G (omase.control_law.ControlLaw): K(s) = G o F(s)

    def __post_init__(self):
        if not isinstance(self.Q, GAF):
            self.Q = GAF(fun=self.Q)
        self.G = np.asarray(self.G, float).reshape(len(self.actuators), len(self.sensors))
        n = self.n
        self.Cr = np.array([s.modal if s.kind == "rate" else np.zeros(n) for s in self.sensors]).reshape(-1, n)
        self.Ca = np.array([s.modal if s.kind == "acceleration" else np.zeros(n) for s in self.sensors]).reshape(-1, n)
        if self.neutral is None:
            Q0 = np.real(self.Q(0.0))[:, :n]
            kn = np.max(np.abs(self.Ks)) or 1.0
            qn = np.max(np.abs(Q0)) or 1.0
            self.neutral = (np.max(np.abs(self.Ks), axis=0) <= 1e-10 * kn) & (np.max(np.abs(Q0), axis=0) <= 1e-4 * qn)

    @classmethod
    def from_model(cls, model, G: np.ndarray | None = None, gaf: GAF | None = None) -> FDSystem:
        """The exact system of an :class:`omase.statespace.ASEModel` (its tabulated aerodynamics ``model.gaf``)."""
        gaf = model.gaf if gaf is None else gaf
        if gaf is None:
            raise ValueError("the model carries no tabulated or analytic Q(ik)")
        return cls(
            np.asarray(model.Ms, float),
            np.asarray(model.Ks, float),
            np.asarray(model.Bs, float),
            np.asarray(model.Mc, float),
            gaf,
            model.b,
            model.V,
            list(model.actuators),
            list(model.surface_of),
            list(model.sensors),
            np.asarray(model.G if G is None else G, float),
            law=model.law,
        )

    @classmethod
    def from_case(cls, case, G: np.ndarray | None = None) -> FDSystem:
        """The exact system of a case: its structure, control loop and tabulated ``[Qs Qc](ik)``."""
        return cls(
            np.asarray(case.Ms, float),
            np.asarray(case.Ks, float),
            np.asarray(case.Bs, float),
            np.asarray(case.Mc, float),
            GAF(case.k, np.concatenate([case.Qs, case.Qc], axis=2)),
            case.b,
            case.V,
            list(case.actuators),
            [case.surfaces.index(a.surface) for a in case.actuators],
            list(case.sensors),
            np.array(case.G if G is None else G, float),
            law=case.law,
        )

    @property
    def n(self) -> int:
        return self.Ms.shape[0]

    @property
    def omega_max(self) -> float:
        """Top of the frequency range where Q is known at this V."""
        return self.Q.k_max * self.V / self.b

    def with_gains(self, G: np.ndarray) -> FDSystem:
        return replace(self, G=np.asarray(G, float))

    # Control loop ---------------------------------------------------------------------------------
    def T(self, s: complex) -> np.ndarray:
        """(nc, na): surface deflections per actuator command (Eq. 6 transfer functions)."""
        return self._T(s)[0]

    def _T(self, s: complex) -> tuple[np.ndarray, np.ndarray]:
        nc = self.Mc.shape[1]
        T = np.zeros((nc, len(self.actuators)), complex)
        dT = np.zeros_like(T)
        for i, a in enumerate(self.actuators):
            T[self.surface_of[i], i], dT[self.surface_of[i], i] = actuator_response(a, s)
        return T, dT

    def C(self, s: complex) -> np.ndarray:
        """(ns, n): sensor readings per generalized coordinate (Eq. 8)."""
        return s * self.Cr + s * s * self.Ca

    def filters(self, s: complex) -> tuple[np.ndarray, np.ndarray]:
        """``F(s)`` and ``dF/ds`` (na, ns): each loop's filter chain (1 and 0 without a law)."""
        shape = (len(self.actuators), len(self.sensors))
        if self.law is None:
            return np.ones(shape), np.zeros(shape)
        return self.law.response(s, shape), self.law.dresponse(s, shape)

    def K(self, s: complex, G: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The control law at s, ``K = G o F(s)`` (elementwise), and ``dK/ds``."""
        G = self.G if G is None else G
        if self.law is None:
            return G, np.zeros_like(G)
        F, dF = self.filters(s)
        return G * F, G * dF

    def loop(self, s: complex, G: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``L = T K C`` (nc, n) and ``dL/ds``."""
        G = self.G if G is None else G
        nc = self.Mc.shape[1]
        if not G.size or not np.any(G):
            z = np.zeros((nc, self.n), complex)
            return z, z
        T, dT = self._T(s)
        K, dK = self.K(s, G)
        C = s * self.Cr + s * s * self.Ca
        dC = self.Cr + 2 * s * self.Ca
        return T @ K @ C, dT @ K @ C + T @ dK @ C + T @ K @ dC

    def loop_many(self, s: np.ndarray, G: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`loop` at every s of an array: ``L`` and ``dL/ds`` stacked (m, nc, n)."""
        G = self.G if G is None else G
        nc, m = self.Mc.shape[1], s.size
        if not G.size or not np.any(G):
            z = np.zeros((m, nc, self.n), complex)
            return z, z
        na = len(self.actuators)
        T = np.zeros((m, nc, na), complex)
        dT = np.zeros_like(T)
        for i, a in enumerate(self.actuators):
            T[:, self.surface_of[i], i], dT[:, self.surface_of[i], i] = actuator_response(a, s)
        if self.law is None:
            K, dK = np.broadcast_to(G, (m, *G.shape)), np.zeros((m, *G.shape))
        else:
            K, dK = G * self.law.response_many(s, G.shape), G * self.law.dresponse_many(s, G.shape)
        sc = s[:, None, None]
        C = sc * self.Cr + sc * sc * self.Ca
        dC = self.Cr + 2 * sc * self.Ca
        return T @ K @ C, dT @ K @ C + T @ dK @ C + T @ K @ dC

    def parts_many(self, omega: np.ndarray, G: np.ndarray | None = None, V: float | None = None, derivs: bool = False):
        """:meth:`parts` at every omega of an array, stacked (m, n, n): one spline evaluation and one set of
        products for the whole array (the exact sweep's grid)."""
        G = self.G if G is None else G
        V = self.V if V is None else V
        omega = np.asarray(omega, float)
        s = 1j * omega
        n = self.n
        kk = omega * self.b / V
        Qk = self.Q.many(kk)
        Qs, Qc = Qk[:, :, :n], Qk[:, :, n:]
        L, dL = self.loop_many(s, G)
        w = omega[:, None, None]
        Z0 = -(w**2) * self.Ms + (1j * w) * self.Bs + self.Ks - w**2 * (self.Mc @ L)
        Z1 = Qs + Qc @ L
        if not derivs:
            return Z0, Z1
        dQ = self.Q.many(kk, 1) * (self.b / V)
        dLw = 1j * dL
        dZ0 = -2 * w * self.Ms + 1j * self.Bs - 2 * w * (self.Mc @ L) - w**2 * (self.Mc @ dLw)
        dZ1 = dQ[:, :, :n] + dQ[:, :, n:] @ L + Qc @ dLw
        return Z0, Z1, dZ0, dZ1

    # The boundary matrices ------------------------------------------------------------------------
    def parts(self, omega: float, G: np.ndarray | None = None, V: float | None = None, derivs: bool = False):
        """``(Z0, Z1)`` at ``s = i omega`` (and, with ``derivs``, ``dZ0/domega, dZ1/domega``)."""
        G = self.G if G is None else G
        V = self.V if V is None else V
        s = 1j * omega
        n = self.n
        kk = omega * self.b / V
        Qk = self.Q(kk)
        Qs, Qc = Qk[:, :n], Qk[:, n:]
        L, dL = self.loop(s, G)
        Z0 = -(omega**2) * self.Ms + s * self.Bs + self.Ks - omega**2 * (self.Mc @ L)
        Z1 = Qs + Qc @ L
        if not derivs:
            return Z0, Z1
        dQ = self.Q.dk(kk) * (self.b / V)
        dLw = 1j * dL
        dZ0 = -2 * omega * self.Ms + 1j * self.Bs - 2 * omega * (self.Mc @ L) - omega**2 * (self.Mc @ dLw)
        dZ1 = dQ[:, :n] + dQ[:, n:] @ L + Qc @ dLw
        return Z0, Z1, dZ0, dZ1

    def Z(self, omega: float, q: float, G: np.ndarray | None = None, V: float | None = None) -> np.ndarray:
        Z0, Z1 = self.parts(omega, G, V)
        return Z0 + q * Z1

    def Zp(self, omega: float, q: float, G: np.ndarray | None = None, V: float | None = None) -> np.ndarray:
        """``dZ/dp`` at ``p = i omega`` (analytic continuation: ``d/dp = -i d/domega`` on the axis)."""
        _, _, dZ0, dZ1 = self.parts(omega, G, V, derivs=True)
        return -1j * (dZ0 + q * dZ1)

    # p = 0: real roots through the origin ----------------------------------------------------------
    def origin_terms(self, G: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Terms of ``Z~(0) = S0 + q S1 + q (b/V) S2`` (the neutral columns divided by p, so their rate terms
        remain) and of its p-derivative ``Z~_p(0) = P0 + q Pa + q (b/V) Pb + q (b/V)^2 Pc``."""
        G = self.G if G is None else G
        n = self.n
        Q0 = np.real(self.Q(0.0))
        Q1 = np.imag(self.Q.dk(0.0))  # dQ/ds_bar = -i dQ/dk at k = 0, real by the symmetry Q(-ik) = conj Q(ik)
        Q2 = -np.real(self.Q.dk2(0.0))  # d2Q/ds_bar2 = -d2Q/dk2
        nc = self.Mc.shape[1]
        T0 = np.zeros((nc, len(self.actuators)))
        dT0 = np.zeros_like(T0)
        for i, a in enumerate(self.actuators):
            T0[self.surface_of[i], i] = 1.0  # unit DC gain
            dT0[self.surface_of[i], i] = -(1.0 / a.a + 2 * a.zeta / a.omega)
        Gm = G if G.size else np.zeros((len(self.actuators), len(self.sensors)))
        K0, dK0 = self.K(0.0, Gm)
        Gm, dGm = np.real(K0), np.real(dK0)  # the law at p = 0 and its p-derivative (real: filters are real)
        Qc0, Qc1 = Q0[:, n:], Q1[:, n:]
        loop_r = Qc0 @ T0 @ Gm @ self.Cr  # q Qc T(0) K(0) Cr: the rate loop as p -> 0
        nu = self.neutral
        S0, S1, S2 = self.Ks.astype(float).copy(), Q0[:, :n].copy(), np.zeros((n, n))
        P0, Pa, Pb, Pc = self.Bs.astype(float).copy(), loop_r.copy(), Q1[:, :n].copy(), np.zeros((n, n))
        S0[:, nu], S1[:, nu], S2[:, nu] = self.Bs[:, nu], loop_r[:, nu], Q1[:, :n][:, nu]
        P0[:, nu] = self.Ms[:, nu]
        Pa[:, nu] = (Qc0 @ dT0 @ Gm @ self.Cr + Qc0 @ T0 @ dGm @ self.Cr + Qc0 @ T0 @ Gm @ self.Ca)[:, nu]
        Pb[:, nu] = (Qc1 @ T0 @ Gm @ self.Cr)[:, nu]
        Pc[:, nu] = 0.5 * Q2[:, :n][:, nu]
        return {"S0": S0, "S1": S1, "S2": S2, "P0": P0, "Pa": Pa, "Pb": Pb, "Pc": Pc}

    def origin_parts(self, G: np.ndarray | None = None, V: float | None = None):
        """At fixed V: ``Z~(0, q) = Z0 + q Z1`` and ``Z~_p(0, q) = P0 + q P1``."""
        t = self.origin_terms(G)
        bv = self.b / (self.V if V is None else V)
        return t["S0"], t["S1"] + bv * t["S2"], t["P0"], t["Pa"] + bv * t["Pb"] + bv * bv * t["Pc"]


def _null_vectors(Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Right and left null vectors (smallest singular vectors) of a nearly singular Z."""
    U, _, Vh = np.linalg.svd(Z)
    return Vh[-1].conj(), U[:, -1]


def _direction(dp: complex) -> str:
    return "unstable" if dp.real > 0 else "stable"


class _FixedVFamily:
    """``omega -> `` the pencil of ``nu = 1/(q + q_ref)``: ``Z1 x = nu (q_ref Z1 - Z0) x``, as
    ``(F, E) = (i Z1, q_ref Z1 - Z0)`` so that a real q is a root ``i nu`` on the imaginary axis."""

    real = False

    def __init__(self, sys: FDSystem, G: np.ndarray, q_ref: float):
        self.sys, self.G, self.q_ref = sys, G, q_ref

    def matrices(self, omega: float):
        Z0, Z1 = self.sys.parts(omega, self.G)
        return 1j * Z1, self.q_ref * Z1 - Z0

    def dmatrices(self, omega: float):
        _, _, dZ0, dZ1 = self.sys.parts(omega, self.G, derivs=True)
        return 1j * dZ1, self.q_ref * dZ1 - dZ0

    def matrices_many(self, omega: np.ndarray):
        Z0, Z1 = self.sys.parts_many(omega, self.G)
        return 1j * Z1, self.q_ref * Z1 - Z0

    def dmatrices_many(self, omega: np.ndarray):
        _, _, dZ0, dZ1 = self.sys.parts_many(omega, self.G, derivs=True)
        return 1j * dZ1, self.q_ref * dZ1 - dZ0


def _real_roots(fam, grid: np.ndarray, ref: float, lo: float, hi: float):
    """``(t, x)`` where a root ``x`` of the family (the Moebius map ``nu = 1/(x + ref)``) is real in ``(lo, hi]``:
    the sweep's crossings of ``i nu`` through the imaginary axis, mapped back."""
    for c in find_crossings(fam, sweep(fam, grid)):
        nu = -1j * c.lam
        if abs(nu.real) < 1e-300:
            continue
        x = 1.0 / nu.real - ref
        if lo < x <= hi:
            yield float(c.t), float(x)


def omega_grid(lo: float, hi: float, n_log: int = 120, n_lin: int = 240) -> np.ndarray:
    """Logarithmic near ``lo`` (low-frequency rigid-body and lag roots) and uniform up to ``hi``."""
    return np.unique(np.r_[np.geomspace(lo, hi, n_log), np.linspace(lo, hi, n_lin)])


@dataclass
class ExactFlutter(LowestInstability):
    """Every exact boundary point at fixed V with q in ``(q_min, q_max]`` and omega in ``[0, omega_max]``;
    ``q_f``, ``omega_f``: the lowest destabilising crossing with omega > 0; ``divergence_q``: the lowest
    destabilising real-root crossing (omega = 0)."""

    crossings: list[ExactCrossing]
    q_min: float
    q_max: float
    omega_max: float
    q_f: float | None = None
    omega_f: float | None = None
    divergence_q: float | None = None
    V_f: float | None = None


def _summarise(res: ExactFlutter) -> ExactFlutter:
    unstable = [c for c in res.crossings if c.direction == "unstable"]
    flut = [c for c in unstable if c.omega > 0]
    div = [c for c in unstable if c.omega == 0]
    if flut:
        c = min(flut, key=lambda c: c.q)
        res.q_f, res.omega_f, res.V_f = c.q, c.omega, c.V
    if div:
        res.divergence_q = min(c.q for c in div)
    return res


def origin_crossings(sys: FDSystem, G: np.ndarray, q_min: float, q_max: float) -> list[ExactCrossing]:
    """Real roots through p = 0 at fixed V: real eigenvalues q in ``(q_min, q_max]`` of ``Z~0 x = -q Z~1 x``."""
    Z0, Z1, P0, P1 = sys.origin_parts(G)
    if not np.any(Z1):
        return []
    with np.errstate(all="ignore"):
        qs, Y, X = sla.eig(Z0, -Z1, left=True, right=True)
    out = []
    for r, q in enumerate(qs):
        if not np.isfinite(q) or abs(q.imag) > 1e-9 * abs(q) or not (q_min < q.real <= q_max):
            continue
        q = float(q.real)
        x, y = X[:, r], Y[:, r]
        dp = -(y.conj() @ Z1 @ x) / (y.conj() @ (P0 + q * P1) @ x)
        out.append(ExactCrossing(q, 0.0, _direction(dp), sys.V, 0.0))
    return out


def k_floor(sys: FDSystem, k_hi: float, matched: bool = False) -> float:
    """The reduced frequency below which the exact solution looks for crossings at the origin only (zero
    frequency): a tenth of the lowest nonzero tabulated k (below it the tables hold the steady values alone), or
    for an analytic Q a fixed fraction of the top of the range ``k_hi``. A state-space crossing below it is
    non-oscillatory to the resolution of the tables and is checked as one (:func:`omase.verification.check_flutter`).
    """
    if sys.Q.tabulated:
        return 0.1 * float(sys.Q.k_table[1])
    return (1e-3 if matched else 1e-4) * k_hi


def exact_flutter(
    sys: FDSystem,
    q_max: float,
    q_min: float | None = None,
    G: np.ndarray | None = None,
    omega_max: float | None = None,
    omega_min: float | None = None,
) -> ExactFlutter:
    """Every exact boundary point (fixed V) with q in ``(q_min, q_max]`` (default ``q_min = Q_START q_max``, the
    state-space sweep's first point) and omega up to ``omega_max`` (default: the tabulated range).

    The omega sweep follows every root ``q(omega)`` of the boundary pencil with the tracking and refinement
    of the state-space sweeps; each real positive q is refined by Newton to relative 1e-10 in omega.
    """
    G = sys.G if G is None else np.asarray(G, float)
    q_min = Q_START * q_max if q_min is None else q_min
    w_hi = sys.omega_max if omega_max is None else min(omega_max, sys.omega_max)
    if not np.isfinite(w_hi):
        raise ValueError("omega_max is needed for an analytic Q without a tabulated range")
    w_lo = k_floor(sys, w_hi * sys.b / sys.V) * sys.V / sys.b if omega_min is None else omega_min
    fam = _FixedVFamily(sys, G, q_max)
    out = origin_crossings(sys, G, q_min, q_max)
    for w, q in _real_roots(fam, omega_grid(w_lo, w_hi), q_max, q_min, q_max):
        Z0, Z1, dZ0, dZ1 = sys.parts(w, G, derivs=True)
        x, y = _null_vectors(Z0 + q * Z1)
        dp = -1j * (y.conj() @ Z1 @ x) / (y.conj() @ (dZ0 + q * dZ1) @ x)
        out.append(ExactCrossing(float(q), w, _direction(dp), sys.V, w * sys.b / sys.V))
    out.sort(key=lambda c: c.q)
    return _summarise(ExactFlutter(out, q_min, q_max, w_hi))


def refine_exact(sys: FDSystem, q0: float, omega0: float, G: np.ndarray | None = None) -> ExactCrossing | None:
    """The exact boundary point nearest a state-space crossing ``(q0, omega0)``, omega0 > 0 (the check of the
    large-model path: a few eigen-solutions instead of a sweep). None when no real q lies within a factor 2."""
    G = sys.G if G is None else np.asarray(G, float)
    fam = _FixedVFamily(sys, G, 2 * q0)
    ref = 1.0 / (q0 + 2 * q0)

    def im_q(w):
        F, E = fam.matrices(w)
        nu = -1j * sla.eigvals(F, E)
        r = nu[np.argmin(np.abs(nu - ref))]
        return r.imag, 1.0 / r.real - 2 * q0

    for span in (0.02, 0.05, 0.15, 0.4):
        a, b_ = omega0 * (1 - span), omega0 * (1 + span)
        if min(a, b_) <= 0 or b_ > sys.omega_max:
            continue
        ga, gb = im_q(a)[0], im_q(b_)[0]
        if np.sign(ga) != np.sign(gb):
            w = brentq(lambda w: im_q(w)[0], a, b_, xtol=1e-12 * omega0)
            q = im_q(w)[1]
            if 0.5 * q0 < q < 2 * q0:
                Z0, Z1, dZ0, dZ1 = sys.parts(w, G, derivs=True)
                x, y = _null_vectors(Z0 + q * Z1)
                dp = -1j * (y.conj() @ Z1 @ x) / (y.conj() @ (dZ0 + q * dZ1) @ x)
                return ExactCrossing(float(q), float(w), _direction(dp), sys.V, w * sys.b / sys.V)
    return None


# Matched point ------------------------------------------------------------------------------------
class _MatchedFamily:
    """``k -> `` the linearised quadratic eigenvalue problem ``(K0 + V K1 + V^2 K2) z = 0`` in V (states
    ``z = (xi, x_ac)``, q = rho V^2 / 2, s = i k V / b), Moebius-mapped to ``nu = 1/(V + V_ref)``."""

    real = False

    def __init__(self, sys: FDSystem, density: float, G: np.ndarray, V_ref: float):
        self.sys, self.rho, self.G, self.V_ref = sys, density, G, V_ref
        n, na = sys.n, len(sys.actuators)
        self.n, self.na, self.Nz = n, na, n + 3 * na
        A = np.zeros((3 * na, 3 * na))
        B = np.zeros((3 * na, na))
        P = np.zeros((sys.Mc.shape[1], 3 * na))
        for i, a in enumerate(sys.actuators):
            r = slice(3 * i, 3 * i + 3)
            row, g = actuator_coefficients(a.a, a.omega, a.zeta)
            A[r, r] = np.array([[0, 1, 0], [0, 0, 1], row])
            B[3 * i + 2, i] = g
            P[sys.surface_of[i], 3 * i] = 1.0
        Gm = G if G.size else np.zeros((na, len(sys.sensors)))
        BG = B @ Gm
        if sys.law is not None and sys.law.loops:
            # The filters' states join the actuators': s x_f = A_f x_f + B_f y, z = C_f x_f + D_f y, and
            # u = G_y y + G_z z, so the controller is s c = A_c c + B_c y with c = (x_ac, x_f).
            A_f, B_f, C_f, D_f, pairs = stacked(sys.law, len(sys.sensors))
            G_y, G_z = Gm.copy(), np.zeros((na, len(pairs)))
            for l, (i, j) in enumerate(pairs):
                G_z[i, l], G_y[i, j] = Gm[i, j], 0.0
            nl = A_f.shape[0]
            A = np.block([[A, B @ G_z @ C_f], [np.zeros((nl, A.shape[0])), A_f]])
            BG = np.vstack([B @ (G_y + G_z @ D_f), B_f])
            P = np.hstack([P, np.zeros((P.shape[0], nl))])
            self.Nz = n + A.shape[0]
        self.A_ac, self.B_ac, self.P = A, B, P
        self.BGCr, self.BGCa = BG @ sys.Cr, BG @ sys.Ca

    def K(self, k: float, derivs: bool = False):
        s, n, Nz = self.sys, self.n, self.Nz
        kb = k / s.b
        Q = s.Q(k)
        K0 = np.zeros((Nz, Nz), complex)
        K1 = np.zeros_like(K0)
        K2 = np.zeros_like(K0)
        K0[:n, :n] = s.Ks
        K0[n:, n:] = -self.A_ac
        K1[:n, :n] = 1j * kb * s.Bs
        K1[n:, :n] = -1j * kb * self.BGCr
        K1[n:, n:] = 1j * kb * np.eye(Nz - n)
        K2[:n, :n] = -(kb**2) * s.Ms + 0.5 * self.rho * Q[:, :n]
        K2[:n, n:] = (-(kb**2) * s.Mc + 0.5 * self.rho * Q[:, n:]) @ self.P
        K2[n:, :n] = kb**2 * self.BGCa
        if not derivs:
            return K0, K1, K2
        dQ = s.Q.dk(k)
        d1 = np.zeros_like(K0)
        d2 = np.zeros_like(K0)
        d1[:n, :n] = 1j / s.b * s.Bs
        d1[n:, :n] = -1j / s.b * self.BGCr
        d1[n:, n:] = 1j / s.b * np.eye(Nz - n)
        d2[:n, :n] = -2 * kb / s.b * s.Ms + 0.5 * self.rho * dQ[:, :n]
        d2[:n, n:] = (-2 * kb / s.b * s.Mc + 0.5 * self.rho * dQ[:, n:]) @ self.P
        d2[n:, :n] = 2 * kb / s.b * self.BGCa
        return K0, K1, K2, d1, d2

    def _lin(self, K0, K1, K2):
        Nz = self.Nz
        I, O = np.eye(Nz), np.zeros((Nz, Nz))
        F0 = np.block([[O, I], [-K0, -K1]])
        E0 = np.block([[I, O], [O, K2]])
        return F0, E0

    def matrices(self, k: float):
        F0, E0 = self._lin(*self.K(k))
        return 1j * E0, F0 + self.V_ref * E0

    def dmatrices(self, k: float):
        _, _, _, d1, d2 = self.K(k, derivs=True)
        O = np.zeros((self.Nz, self.Nz))
        dE0 = np.block([[O, O], [O, d2]])
        dF0 = np.block([[O, O], [O, -d1]])
        return 1j * dE0, dF0 + self.V_ref * dE0


def _matched_direction(sys: FDSystem, density: float, G: np.ndarray, V: float, omega: float) -> str:
    """Sign of Re dp/dV at a matched boundary point (q = rho V^2 / 2 moves with V)."""
    q = 0.5 * density * V * V
    n = sys.n
    Z0, Z1 = sys.parts(omega, G, V)
    x, y = _null_vectors(Z0 + q * Z1)
    p = 1j * omega
    kk = omega * sys.b / V
    Qs_bar = -1j * sys.Q.dk(kk)  # dQ/ds_bar
    L, _ = sys.loop(p, G)
    ZV = density * V * Z1 + q * (Qs_bar[:, :n] + Qs_bar[:, n:] @ L) * (-p * sys.b / V**2)
    Zp = sys.Zp(omega, q, G, V)
    return _direction(-(y.conj() @ ZV @ x) / (y.conj() @ Zp @ x))


def exact_matched(
    sys: FDSystem,
    density: float,
    q_max: float,
    G: np.ndarray | None = None,
    V_min: float | None = None,
    k_min: float | None = None,
) -> ExactFlutter:
    """Every exact matched-point boundary point at ``density``: airspeeds V in ``(V_min, V_max]`` (``V_max``
    from ``q_max = rho V_max^2 / 2``, ``V_min`` default 2 % of it as the state-space sweep) with a root at
    ``i omega``, ``omega = k V / b``, k over the tabulated range, and real roots through the origin."""
    G = sys.G if G is None else np.asarray(G, float)
    V_max = float(np.sqrt(2.0 * q_max / density))
    V_min = 0.02 * V_max if V_min is None else V_min
    k_hi = sys.Q.k_max
    k_lo = k_floor(sys, k_hi, matched=True) if k_min is None else k_min
    fam = _MatchedFamily(sys, density, G, V_max)
    out = []
    for k, V in _real_roots(fam, omega_grid(k_lo, k_hi), V_max, V_min, V_max):
        w = k * V / sys.b
        out.append(ExactCrossing(0.5 * density * V * V, w, _matched_direction(sys, density, G, V, w), V, k))
    out += _matched_origin(sys, density, G, V_min, V_max)
    out.sort(key=lambda c: c.q)
    res = ExactFlutter(out, 0.5 * density * V_min**2, q_max, k_hi * V_max / sys.b)
    return _summarise(res)


def _matched_origin(sys: FDSystem, density: float, G: np.ndarray, V_min: float, V_max: float) -> list[ExactCrossing]:
    """Real roots through p = 0 on a matched sweep: ``Z~(0; V) = S0 + V (rho b / 2) S2 + V^2 (rho / 2) S1``."""
    t = sys.origin_terms(G)
    C0, C1, C2 = t["S0"], 0.5 * density * sys.b * t["S2"], 0.5 * density * t["S1"]
    if not np.any(C1) and not np.any(C2):
        return []
    N = C0.shape[0]
    I, O = np.eye(N), np.zeros((N, N))
    with np.errstate(all="ignore"):
        Vr = sla.eigvals(np.block([[O, I], [-C0, -C1]]), np.block([[I, O], [O, C2]]))
    out = []
    for V in Vr:
        if not np.isfinite(V) or abs(V.imag) > 1e-9 * abs(V) or not (V_min < V.real <= V_max):
            continue
        V = float(V.real)
        q = 0.5 * density * V * V
        x, y = _null_vectors(C0 + V * C1 + V * V * C2)
        bv = sys.b / V
        Zp = t["P0"] + q * (t["Pa"] + bv * t["Pb"] + bv * bv * t["Pc"])
        dp = -(y.conj() @ (C1 + 2 * V * C2) @ x) / (y.conj() @ Zp @ x)
        out.append(ExactCrossing(q, 0.0, _direction(dp), V, 0.0))
    return out


# Margins ------------------------------------------------------------------------------------------
class ExactSolveError(RuntimeError):
    """The exact solution could not be evaluated where it needed to be (the message says where)."""


def _broken_loop(sys: FDSystem, q: float, i: int, j: int, omega: float) -> complex:
    """``h(omega) = v^T Za^-1 u``: the loop through G_ij (opened) from command u_i to sensor y_j, the other
    loops closed; a root sits at ``i omega`` when ``1 + G_ij h = 0``."""
    G0 = np.array(sys.G, float, copy=True)
    G0[i, j] = 0.0
    Z0, Z1 = sys.parts(omega, G0)
    s = 1j * omega
    n = sys.n
    Qc = sys.Q(omega * sys.b / sys.V)[:, n:]
    u = (-(omega**2) * sys.Mc + q * Qc) @ sys.T(s)[:, i]
    v = sys.C(s)[j] * sys.filters(s)[0][i, j]  # the loop's filter chain is part of the broken loop
    return complex(v @ np.linalg.solve(Z0 + q * Z1, u))


def _broken_loop_many(sys: FDSystem, q: float, i: int, j: int, omega: np.ndarray) -> np.ndarray:
    """:func:`_broken_loop` at every omega of an array (one stacked solve); LinAlgError when any is singular."""
    G0 = np.array(sys.G, float, copy=True)
    G0[i, j] = 0.0
    omega = np.asarray(omega, float)
    Z0, Z1 = sys.parts_many(omega, G0)
    s = 1j * omega
    n = sys.n
    Qc = sys.Q.many(omega * sys.b / sys.V)[:, :, n:]
    t = actuator_response(sys.actuators[i], s)[0]
    u = (-(omega[:, None] ** 2) * sys.Mc[:, sys.surface_of[i]] + q * Qc[:, :, sys.surface_of[i]]) * t[:, None]
    f = sys.law.response_many(s, sys.G.shape)[:, i, j] if sys.law is not None else np.ones(omega.size)
    v = (s[:, None] * sys.Cr[j] + (s * s)[:, None] * sys.Ca[j]) * f[:, None]
    x = np.linalg.solve(Z0 + q * Z1, u[:, :, None])[:, :, 0]
    return np.einsum("mi,mi->m", v, x)


def _broken_loop_origin(sys: FDSystem, q: float, i: int, j: int) -> complex | None:
    """``h`` at p = 0 after the neutral-mode deflation (a rate loop through a rigid-body rate), or None."""
    if not np.any(sys.neutral):
        return None
    G0 = np.array(sys.G, float, copy=True)
    G0[i, j] = 0.0
    Z0, Z1, _, _ = sys.origin_parts(G0)
    n = sys.n
    Qc0 = np.real(sys.Q(0.0))[:, n:]
    u = q * Qc0[:, sys.surface_of[i]]
    v = np.where(sys.neutral, sys.Cr[j], 0.0) * np.real(sys.filters(0.0)[0][i, j])
    if not np.any(v) or not np.any(u):
        return None
    try:
        return complex(v @ np.linalg.solve(Z0 + q * Z1, u))
    except np.linalg.LinAlgError:
        return None


def _adaptive_grid(
    fun: Callable[[float], complex],
    lo: float,
    hi: float,
    n0: int = 400,
    depth: int = 10,
    many: Callable[[np.ndarray], np.ndarray] | None = None,
):
    """Sample ``r = fun(omega)`` finely enough that its phase and log-modulus change little between points
    (``many``: ``fun`` on an array at once, the same values)."""

    def values(ws):
        return list(many(np.array(ws))) if many is not None else [fun(x) for x in ws]

    w = list(omega_grid(lo, hi, n0 // 3, 2 * n0 // 3))
    r = values(w)
    for _ in range(depth):
        new = []
        for a, b_, ra, rb in zip(w[:-1], w[1:], r[:-1], r[1:]):
            if ra == 0 or rb == 0 or not (np.isfinite(ra) and np.isfinite(rb)):
                continue
            dphi = abs(np.angle(rb / ra))
            dmag = abs(np.log(abs(rb) / abs(ra)))
            if (dphi > 0.25 or dmag > 0.25) and (b_ - a) > 1e-9 * b_:
                new.append(0.5 * (a + b_))
        if not new:
            break
        vals = dict(zip(new, values(new)))
        merged = sorted(set(w) | set(new))
        old = dict(zip(w, r))
        old.update(vals)
        w, r = merged, [old[x] for x in merged]
    return np.array(w), np.array(r)


def exact_margins(
    sys: FDSystem,
    q: float,
    i: int,
    j: int,
    omega_max: float | None = None,
    gain_range: float = GAIN_RANGE,
) -> dict[str, tuple[float, float] | None]:
    """Exact gain and phase margins ``(value, omega)`` of the loop through ``G_ij`` at dynamic pressure q.

    ``r(omega) = -1 / (G_n h(omega))`` is the factor on ``G_n`` that puts a root at ``i omega``. GM+ is the
    smallest real ``kappa = r`` in ``(1, gain_range]``, GM- the largest in ``[1/gain_range, 1)`` (dB); PM+ / PM-
    the smallest rotations ``theta = arg r < 0`` / ``> 0`` with ``|r| = 1`` (``PM = -theta`` in degrees).
    Only omega > 0 (upper half-plane roots), and real roots at the origin for the gain margins. The search
    covers the tabulated range (``omega_max``) as the state-space margins search gains 0.01x..100x.
    """
    Gn = sys.G[i, j]
    w_hi = sys.omega_max if omega_max is None else min(omega_max, sys.omega_max)
    k_lo = sys.Q.k_table[1] if sys.Q.tabulated else 1e-3 * w_hi * sys.b / sys.V
    w_lo = 0.1 * k_lo * sys.V / sys.b

    def r_of(w):
        # A closed-loop root exactly at i w makes the broken loop singular there: a point beside it (1e-9 away)
        # is evaluated instead; if that fails too, the check says so rather than skip the interval.
        for x in (w, w * (1 + 1e-9), w * (1 - 1e-9)):
            try:
                h = _broken_loop(sys, q, i, j, x)
            except np.linalg.LinAlgError:
                continue
            return -1.0 / (Gn * h) if h != 0 else complex(np.inf)
        raise ExactSolveError(
            f"the broken loop through G[{i},{j}] at q = {q:g} is singular at omega = {w:.6g} rad/s and beside it"
        )

    def r_many(ws):
        try:
            h = _broken_loop_many(sys, q, i, j, ws)
        except np.linalg.LinAlgError:  # a root exactly on the axis at one of them: point by point, as r_of
            return np.array([r_of(x) for x in ws])
        with np.errstate(divide="ignore"):
            return np.where(h != 0, -1.0 / (Gn * h), complex(np.inf))

    ws, rs = _adaptive_grid(r_of, w_lo, w_hi, many=r_many)
    gm_pos = gm_neg = pm_pos = pm_neg = None

    def take_gain(kappa, w):
        nonlocal gm_pos, gm_neg
        if not (kappa > 0):
            return
        db = DB * np.log(kappa)
        if 1 < kappa <= gain_range and (gm_pos is None or db < gm_pos[0]):
            gm_pos = (float(db), float(w))
        if 1 / gain_range <= kappa < 1 and (gm_neg is None or db > gm_neg[0]):
            gm_neg = (float(db), float(w))

    h0 = _broken_loop_origin(sys, q, i, j)
    if h0 is not None and h0 != 0:
        take_gain((-1.0 / (Gn * h0)).real, 0.0)
    for w0, w1, r0, r1 in zip(ws[:-1], ws[1:], rs[:-1], rs[1:]):
        if not (np.isfinite(r0) and np.isfinite(r1)):
            continue
        if np.sign(r0.imag) != np.sign(r1.imag) and abs(np.angle(r1 / r0)) < 2.5:  # not through a pole
            w = brentq(lambda x: r_of(x).imag, w0, w1, xtol=1e-13 * w1, rtol=1e-14)
            take_gain(r_of(w).real, w)
        if np.sign(abs(r0) - 1) != np.sign(abs(r1) - 1):
            w = brentq(lambda x: abs(r_of(x)) - 1.0, w0, w1, xtol=1e-13 * w1, rtol=1e-14)
            theta = float(np.angle(r_of(w)))
            pm = -DEG * theta
            if theta < 0 and (pm_pos is None or pm < pm_pos[0]):
                pm_pos = (pm, float(w))
            if theta > 0 and (pm_neg is None or pm > pm_neg[0]):
                pm_neg = (pm, float(w))
    return {"gm_pos": gm_pos, "gm_neg": gm_neg, "pm_pos": pm_pos, "pm_neg": pm_neg}


__all__ = [
    "GAF",
    "ExactCrossing",
    "ExactFlutter",
    "FDSystem",
    "exact_flutter",
    "exact_margins",
    "exact_matched",
    "refine_exact",
    "tabulated_gaf",
]


# Disk margins --------------------------------------------------------------------------------------
def exact_disk_margins(
    sys: FDSystem,
    q: float,
    acts: list[int],
    sigma: float = 0.0,
    omega_max: float | None = None,
    multiloop: bool = True,
    seeds=(),
) -> tuple[list[float], float | None]:
    """Exact disk sizes ``alpha`` at q of the loops broken at the commands of actuators ``acts`` (loop at a time,
    then all at once with the D-scaled bound), from the tabulated ``Q(ik)``: ``P = C Z(i omega, q)^-1 (q Qc -
    omega^2 Mc) T`` with every loop open, ``L = K(i omega) P``, ``S = (I + L)^-1`` over the tabulated range.
    ``seeds`` [rad/s]: frequencies where sharp peaks are expected (the state-space peaks and lightly damped
    roots), sampled exactly by the search so a narrow resonance between grid points is not missed."""

    n = sys.n
    w_hi = sys.omega_max if omega_max is None else min(omega_max, sys.omega_max)
    k_lo = sys.Q.k_table[1] if sys.Q.tabulated else 1e-3 * w_hi * sys.b / sys.V
    w_lo = 0.1 * k_lo * sys.V / sys.b
    G0 = np.zeros_like(sys.G)
    c0 = 0.5 * (1 - sigma)
    cache: dict[float, np.ndarray] = {}

    def S(w: float) -> np.ndarray:
        if w not in cache:
            s = 1j * w
            Z0, Z1 = sys.parts(w, G0)
            Qc = sys.Q(w * sys.b / sys.V)[:, n:]
            U = (-(w**2) * sys.Mc + q * Qc) @ sys.T(s)[:, acts]
            P = sys.C(s) @ np.linalg.solve(Z0 + q * Z1, U)
            K = sys.K(s)[0][acts]
            # Z holds the loop with a plus sign (Z(G) = Z(0) + U G C), so L = K P here: a root where det(I + L) = 0.
            cache[w] = np.linalg.inv(np.eye(len(acts)) + K @ P)
        return cache[w]

    alphas = []
    for l in range(len(acts)):
        alphas.append(1.0 / peak(lambda x, l=l: abs(S(x)[l, l] - c0), w_lo, w_hi, seeds=seeds)[1])
    multi = None
    if multiloop and len(acts) > 1:
        I = np.eye(len(acts))
        m = peak(
            lambda x: perron_bound(S(x) - c0 * I), w_lo, w_hi, fine=lambda x: mu_upper(S(x) - c0 * I)[0], seeds=seeds
        )[1]
        multi = 1.0 / m
    return alphas, multi
