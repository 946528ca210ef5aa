"""Disk margins at q_d, loop at a time and all loops at once, with their analytic derivatives.

The loops are broken at the actuator commands u (one loop per actuator with a nonzero gain; docs/conventions.md).
With every loop broken, the plant from the commands to the sensors (and a dynamic law's filter outputs) is
``P(s) = W(s) (s E - F)^-1 B_sel``, ``E, F`` the open-loop pencil at q_d (filters inside it), ``B_sel`` the
actuator columns, ``W = Cv + s Ca``. With positive feedback ``u = G y`` the negative-feedback loop transfer
matrix is ``L = -K P`` (``K`` the gains of those actuators, on the filter outputs for filtered loops) and the
sensitivity ``S = (I + L)^-1``; a root crosses the axis at ``i omega`` when ``det(I + L) = 0``.

Disk margins (Seiler, Packard and Gahinet, IEEE Control Systems 40(5), 2020), skew ``sigma``:

- loop at a time (actuator i, the other loops closed): ``alpha_i = 1 / max_omega |S_ii(i omega) - (1 - sigma)/2|``
  (``S_ii`` is the sensitivity of loop i with the others closed);
- all loops at once, independent complex perturbations in each: ``alpha = 1 / max_omega mu(S + (sigma - 1)/2 I)``,
  ``mu`` bounded from above by ``min_D sigma_max(D X D^-1)`` over positive diagonal ``D`` (an upper bound of mu,
  so the multiloop margin is a lower bound: conservative; ``method`` says so).

The gain range is the disk's real-axis intercepts ``gamma_min = (2 - alpha (1 - sigma)) / (2 + alpha (1 + sigma))``,
``gamma_max = (2 + alpha (1 - sigma)) / (2 - alpha (1 + sigma))`` (infinite when ``alpha (1 + sigma) >= 2``); the
phase margin ``acos((1 + gamma_min gamma_max) / (gamma_min + gamma_max))`` (``2 atan(alpha/2)`` for sigma = 0).

Derivatives: at the peak frequency the derivative of the peak is the partial derivative there (the peak
condition removes ``d omega/dp``; for mu also ``dD/dp``): ``dm = Re(tr(Lambda dS))`` with ``Lambda`` the
peak's weight, ``dS = -S dL S`` and ``dL`` from the same pencil arrays, so every design variable follows by the
chain rule of :func:`omase.statespace.pencil_partials` (the OpenMDAO route) from one linear solve per peak.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import CaseError
from ..statespace import Pencil, pencil_eigen_derivatives
from .damping import damping_indicator
from .eigen import at_origin, eig_lr
from .margins import roots_stable
from .peaks import mu_upper, peak, perron_bound


@dataclass
class DiskMargin:
    """One disk margin: ``alpha``, its frequency ``omega`` [rad/s], the gain range ``(gm_lo_db, gm_hi_db)``
    (``gm_hi_db`` None when the disk reaches infinity), the phase margin ``pm_deg`` (None: every phase), the
    skew, and for the multiloop margin the scaling ``D`` at the peak."""

    alpha: float
    omega: float
    sigma: float
    gm_lo_db: float | None
    gm_hi_db: float | None
    pm_deg: float | None
    loop: int | None = None  # the actuator whose command the loop is broken at (None: all loops at once)
    D: np.ndarray | None = None
    weight: np.ndarray | None = field(default=None, repr=False)  # Lambda at the peak (derivatives)

    def to_json(self) -> dict:
        return {
            "alpha": self.alpha,
            "omega": self.omega,
            "skew": self.sigma,
            "gm_low_db": self.gm_lo_db,
            "gm_high_db": self.gm_hi_db,
            "pm_deg": self.pm_deg,
        }


def check_skew(sigma: float, where: str = "skew") -> float:
    """The skew of a disk margin: finite and strictly inside (-1, 1) (at +-1 the disk is a half-plane: no gain
    range on one side). A CaseError naming ``where`` otherwise (the CLI's --skew, OpenMDAO's option)."""
    if not (isinstance(sigma, (int, float)) and math.isfinite(sigma) and -1 < sigma < 1):
        raise CaseError(where, "", f"must be between -1 and 1 exclusive (0: balanced), got {sigma!r}")
    return float(sigma)


def disk_geometry(alpha: float, sigma: float) -> tuple[float | None, float | None, float | None]:
    """``(gm_lo_db, gm_hi_db, pm_deg)`` of the disk of size ``alpha`` and skew ``sigma``."""
    g_lo = (2 - alpha * (1 - sigma)) / (2 + alpha * (1 + sigma))
    finite = alpha * (1 + sigma) < 2
    g_hi = (2 + alpha * (1 - sigma)) / (2 - alpha * (1 + sigma)) if finite else np.inf
    lo_db = 20 * np.log10(g_lo) if g_lo > 0 else None
    hi_db = 20 * np.log10(g_hi) if finite else None
    if not finite:
        pm = 90.0 if g_lo <= 0 else float(np.degrees(np.arccos(min(1.0, g_lo))))
    else:
        c = (1 + g_lo * g_hi) / (g_lo + g_hi)
        pm = float(np.degrees(np.arccos(c))) if abs(c) < 1 else None
    return (None if lo_db is None else float(lo_db)), (None if hi_db is None else float(hi_db)), pm


class LoopSystem:
    """The loops broken at the commands of actuators ``acts`` at q_d: ``P(s)``, ``L(s) = -K P(s)``, ``S(s)`` and
    the pieces of their derivatives."""

    def __init__(self, pencil: Pencil, q: float, G: np.ndarray, acts: list[int]):
        self.pencil, self.q, self.acts = pencil, q, list(acts)
        self.K = pencil.gains(G)[self.acts]  # (n_loops, n_outputs): the gains on sensors and filter outputs
        self.F, self.E = pencil.closed(q, np.zeros_like(G))  # the open loop (filters included)
        self.Bs = pencil.B[:, self.acts]
        self._S: dict[float, np.ndarray] = {}
        self.seeds = np.zeros(0)  # the lightly damped closed-loop frequencies the peak search sampled [rad/s]

    def parts(self, omega: float):
        s = 1j * omega
        M = s * self.E - self.F
        R = np.linalg.solve(M, self.Bs)  # (N, n_loops)
        W = self.pencil.Cv + s * self.pencil.Ca
        P = W @ R  # (n_outputs, n_loops)
        S = np.linalg.inv(np.eye(len(self.acts)) - self.K @ P)  # (I + L)^-1, L = -K P
        return s, M, R, W, P, S

    def S(self, omega: float) -> np.ndarray:
        """``S(i omega)``, cached: every loop's peak search and the multiloop one share the grid."""
        key = float(omega)
        if key not in self._S:
            self._S[key] = self.parts(key)[-1]
        return self._S[key]

    def derivatives(self, omega: float, Lam: np.ndarray) -> dict[str, np.ndarray | float]:
        """``d Re(tr(Lam S)) / d`` every pencil array entry, the gains G (n_act, n_sens) and q: with ``Gam = S Lam
        S``, ``d tr(Lam S) = tr(Gam dK P) + tr(Gam K dP)`` and ``dP = dW R - W M^-1 dM R + W M^-1 dB_sel``."""
        P0 = self.pencil
        s, M, R, W, P, S = self.parts(omega)
        Gam = S @ Lam @ S
        Gp = Gam @ self.K  # (n_loops, n_outputs)
        Lw = np.linalg.solve(M.T, W.T).T  # W M^-1 (n_outputs, N)
        dM = -(R @ Gp @ Lw).T  # d/dM
        dW = (R @ Gp).T  # d/dW (n_outputs, N)
        B = np.zeros(P0.B.shape, complex)
        B[:, self.acts] = (Gp @ Lw).T
        dGa = np.zeros((P0.B.shape[1], P0.Cv.shape[0]), complex)
        dGa[self.acts] = (P @ Gam).T
        dGa = np.real(dGa)
        return {
            "F0": np.real(-dM),
            "E0": np.real(s * dM),
            "B": np.real(B),
            "Cv": np.real(dW),
            "Ca": np.real(s * dW),
            "G": dGa if P0.place is None else P0.place.grad(dGa),
            "q": float(np.real(np.sum(dM * (s * P0.E1 - P0.F1)))),
        }


def omega_range(lam: np.ndarray, omega_max: float | None = None) -> tuple[float, float, np.ndarray]:
    """From the closed-loop roots ``lam``: a hundredth of the slowest oscillatory one to three times the fastest (or
    ``omega_max``), and the frequencies of the lightly damped roots in that range (damping ratio below 0.3): where
    ``|S|`` peaks sharply, so the peak search samples them exactly."""
    osc = np.abs(lam.imag) > 1e-6 * max(np.abs(lam).max(), 1e-300)
    w = np.abs(lam.imag[osc])
    if not w.size:
        w = np.abs(lam[np.abs(lam) > 0])
    lo, hi = 0.01 * float(w.min()), 3.0 * float(w.max())
    hi = hi if omega_max is None else min(hi, omega_max)
    light = lam[osc][-lam[osc].real < 0.3 * np.abs(lam[osc])]
    seeds = np.unique(np.abs(light.imag))
    return lo, hi, seeds[(seeds > lo) & (seeds < hi)]


def loop_actuators(G: np.ndarray) -> list[int]:
    """The actuators whose commands close a loop (a nonzero gain)."""
    return [int(i) for i in np.flatnonzero(np.any(np.asarray(G) != 0, axis=1))]


def disk_margins(
    pencil: Pencil,
    q: float,
    G: np.ndarray,
    acts: list[int] | None = None,
    sigma: float = 0.0,
    omega_max: float | None = None,
    multiloop: bool = True,
    lam: np.ndarray | None = None,
) -> tuple[list[DiskMargin], DiskMargin | None, LoopSystem]:
    """Loop-at-a-time disk margins at the command of every actuator in ``acts`` (default: those with a nonzero
    gain) and, with two loops or more, the multiloop one (D-scaled upper bound of mu), at dynamic pressure q.
    Returns ``(per loop, all at once, the loop system)``; a disk margin is a distance to instability, so the
    nominal closed loop must be stable at q (the caller checks). ``lam``: the closed-loop roots at q, if the caller
    has them."""
    G = np.asarray(G, float)
    acts = loop_actuators(G) if acts is None else list(acts)
    ls = LoopSystem(pencil, q, G, acts)
    lam = eig_lr(*pencil.closed(q, G))[0] if lam is None else lam
    lo, hi, seeds = omega_range(lam, omega_max)
    ls.seeds = seeds
    c0 = 0.5 * (1 - sigma)
    n = len(acts)
    out = []
    for l in range(n):
        w, m = peak(lambda x, l=l: abs(ls.S(x)[l, l] - c0), lo, hi, seeds=seeds)
        f = ls.S(w)[l, l] - c0
        Lam = np.zeros((n, n), complex)
        Lam[l, l] = np.conj(f) / abs(f)
        out.append(DiskMargin(1.0 / m, w, sigma, *disk_geometry(1.0 / m, sigma), loop=acts[l], weight=Lam))
    multi = None
    if multiloop and n > 1:
        I = np.eye(n)
        # The grid uses the Perron-scaled bound (no optimisation: an upper estimate of the D-scaled one), the
        # candidates the optimised bound.
        w, m = peak(
            lambda x: perron_bound(ls.S(x) - c0 * I), lo, hi, fine=lambda x: mu_upper(ls.S(x) - c0 * I)[0], seeds=seeds
        )
        mu, D, u, v = mu_upper(ls.S(w) - c0 * I)
        Lam = (v[:, None] / D[:, None]) * (np.conj(u)[None, :] * D[None, :])  # D^-1 v u^H D
        multi = DiskMargin(1.0 / mu, w, sigma, *disk_geometry(1.0 / mu, sigma), loop=None, D=D, weight=Lam)
    return out, multi, ls


def disk_margin_derivatives(ls: LoopSystem, dm: DiskMargin) -> dict[str, np.ndarray | float]:
    """``d alpha / d`` every pencil array entry, G and q at the margin's peak: ``d alpha = -alpha^2 d m`` with
    ``d m = Re(tr(Lambda dS))`` (the peak and, for mu, the scaling D held: their own conditions remove them)."""
    d = ls.derivatives(dm.omega, dm.weight)
    k = -(dm.alpha**2)
    return {name: k * v for name, v in d.items()}


def disk_continuation(
    pencil: Pencil, q: float, G: np.ndarray, omega_ref: float = 1.0, eig: tuple | None = None
) -> tuple[float, dict]:
    """For an optimiser at a design unstable at q (where no disk margin exists): ``-sigma`` of the most unstable
    root, ``sigma = Re(lambda)/sqrt(|lambda|^2 + omega_ref^2)`` (omega_ref [rad/s], as for ``FM = -1 - sigma``),
    and its derivatives with respect to the pencil arrays, ``G`` and ``q`` (Eq. 15). Both it and the disk margin
    go to 0 where that root reaches the imaginary axis (``|S|`` has the closed-loop poles), so the continued margin
    is continuous there and its gradient points back to stability. Neutral roots at the origin are left out.
    ``eig``: the closed-loop ``(lam, X, Y)`` at q, if the caller has them."""
    lam, X, Y = eig_lr(*pencil.closed(q, G)) if eig is None else eig
    keep = np.flatnonzero(~at_origin(lam))
    k = int(max(keep, key=lambda j: damping_indicator(lam[j], omega_ref)[0]))
    sigma, c = damping_indicator(complex(lam[k]), omega_ref)
    d = pencil_eigen_derivatives(pencil, float(q), G, complex(lam[k]), X[:, k], Y[:, k])
    return -sigma, {n: -np.real(c * v) for n, v in d.items()}


METHOD = "D-scaled maximum singular value (upper bound of mu: the multiloop margin is a lower bound)"


@dataclass
class DiskResult:
    """Disk margins of a model at ``q_design``: per loop (actuator command) and all at once; ``stable`` False when
    the nominal closed loop is unstable there (no disk margin then)."""

    q_design: float
    sigma: float
    stable: bool
    loops: list[DiskMargin]
    multi: DiskMargin | None
    system: LoopSystem | None
    sensors: dict[int, list[int]]  # the sensors each loop's actuator takes (nonzero gains)
    G: np.ndarray | None = None
    continuation: tuple | None = None  # unstable: (-sigma, derivatives) of disk_continuation, for optimisers

    def to_json(self, model) -> dict:
        """The ``disk`` object of ``omase margins --disk --json`` (docs/conventions.md)."""
        acts = [a.surface for a in model.actuators]
        names = [s.name for s in model.sensors]
        loops = [
            {"actuator": acts[d.loop], "sensor": "+".join(names[j] for j in self.sensors[d.loop])} | d.to_json()
            for d in self.loops
        ]
        for x in loops:
            x.pop("skew")
        multi = None
        if self.multi is not None:
            multi = self.multi.to_json() | {"method": METHOD}
            multi.pop("skew")
        out = {"skew": self.sigma, "q_design": self.q_design, "stable": self.stable}
        return out | {"loops": loops, "multiloop": multi}


def disk_analysis(
    model,
    q_design: float,
    G: np.ndarray | None = None,
    sigma: float = 0.0,
    pencil=None,
    acts: list[int] | None = None,
    omega_ref: float | None = None,
) -> DiskResult:
    """Disk margins of ``model`` at q_design (the loops at ``acts``, default the actuators with a nonzero gain),
    or ``stable = False`` (then, with ``omega_ref`` [rad/s], the optimiser's :func:`disk_continuation`). One
    eigen-solution of the closed loop at q_design serves the stability check, the frequency range and the
    continuation."""
    pencil = model.pencil() if pencil is None else pencil
    G = np.asarray(model.G if G is None else G, float)
    acts = loop_actuators(G) if acts is None else list(acts)
    sensors = {i: [int(j) for j in np.flatnonzero(G[i])] or [0] for i in acts}
    eig = eig_lr(*pencil.closed(q_design, G))
    if not roots_stable(eig[0]):
        cont = None if omega_ref is None else disk_continuation(pencil, q_design, G, omega_ref, eig)
        return DiskResult(float(q_design), sigma, False, [], None, None, sensors, G, cont)
    loops, multi, ls = disk_margins(pencil, q_design, G, acts, sigma, lam=eig[0])
    return DiskResult(float(q_design), sigma, True, loops, multi, ls, sensors, G)
