"""Flutter of the closed-loop ASE system (Eq. 10, 13-16): q sweep, crossings, matched point.

q varies at fixed Mach number and true airspeed V (the paper's analysis). The flutter dynamic
pressure ``q_f`` is the lowest q in (0, q_max] at which a root crosses to the right half-plane
with ``omega > 0``; a crossing at ``omega = 0`` is divergence. Roots at the origin for every q
(rigid-body modes without aerodynamic stiffness) are neutral, not flutter.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConvergenceError
from ..statespace import ASEModel, Pencil
from .eigen import EIG_COUNT, Crossing, Sweep, find_crossings, sweep

DEFAULT_N_Q = 61


class QFamily:
    """The closed-loop pencil as a function of dynamic pressure q (gains fixed)."""

    real = True

    def __init__(self, pencil: Pencil, G: np.ndarray | None = None):
        self.pencil = pencil
        self.G = pencil.model.G if G is None else G

    def matrices(self, q: float):
        return self.pencil.closed(q, self.G)

    def dmatrices(self, q: float):
        # Eq. 22-23: only the xi_ddot row block depends on q.
        return self.pencil.F1, self.pencil.E1


@dataclass
class FlutterResult:
    """Outcome of a flutter search; ``q_f is None`` means no flutter below ``q_max``.

    ``critical`` is the refined flutter crossing (eigenvalue, right and left vectors) from which
    every flutter derivative follows (Eq. 18-19).
    """

    q_max: float
    V: float
    b: float
    q_f: float | None
    omega_f: float | None
    mode: int | None
    divergence_q: float | None
    crossings: list[Crossing]
    critical: Crossing | None
    sweep: Sweep
    pencil: Pencil
    G: np.ndarray
    eig_refine: int = 0
    V_f: float | None = None
    density: float | None = None
    unstable_at_start: bool = False
    history: list = field(default_factory=list)

    @property
    def k_f(self) -> float | None:
        return None if self.omega_f is None else self.omega_f * self.b / self.V

    def to_json(self) -> dict:
        """The CLI contract of ``omase flutter --json`` (CONVENTIONS.md)."""
        out = {
            "q_f": self.q_f,
            "omega_f": self.omega_f,
            "k_f": self.k_f,
            "mode": self.mode,
            "divergence_q": self.divergence_q,
            "crossings": [{"q": float(c.t), "omega": c.omega, "direction": c.direction} for c in self.crossings],
        }
        if self.density is not None:
            out["V_f"] = self.V_f
        return out


def _dominant_mode(pencil: Pencil, x: np.ndarray) -> int:
    """In-vacuo structural mode with the largest share of the root's kinetic energy."""
    Ms = pencil.E0[pencil.xd, pencil.xd]
    Ks = -pencil.F0[pencil.xd, pencil.xi]
    lam_s, phi = _vacuo_modes(Ms, Ks)
    eta = np.linalg.solve(phi, x[pencil.xi])
    gm = np.real(np.einsum("ij,ik,kj->j", phi, Ms, phi))
    return int(np.argmax(np.abs(eta) ** 2 * np.abs(gm)))


def _vacuo_modes(Ms: np.ndarray, Ks: np.ndarray):
    w2, phi = np.linalg.eig(np.linalg.solve(Ms, Ks))
    order = np.argsort(w2.real)
    return w2[order].real, phi[:, order].real


def flutter(
    model: ASEModel,
    q_max: float,
    G: np.ndarray | None = None,
    n_q: int = DEFAULT_N_Q,
    progress: Callable[[int, int], None] | None = None,
    pencil: Pencil | None = None,
) -> FlutterResult:
    """Lowest flutter crossing in (0, q_max] of the closed loop with gains ``G`` (Eq. 10).

    Sweeps q on ``n_q`` points (refined adaptively), lists every crossing with its direction,
    and refines each by Newton with dlambda/dq (Eq. 16) to relative 1e-10.
    """
    if not (q_max > 0 and np.isfinite(q_max)):
        raise ValueError(f"q_max must be positive and finite, got {q_max}")
    pencil = model.pencil() if pencil is None else pencil
    G = model.G if G is None else np.asarray(G)
    fam = QFamily(pencil, G)
    q_lo = q_max * 1e-3
    grid = np.linspace(q_lo, q_max, n_q)
    sw = sweep(fam, grid, progress=progress)
    n0 = EIG_COUNT.n
    crossings = find_crossings(fam, sw)
    unstable = [c for c in crossings if c.direction == "unstable"]
    flut = [c for c in unstable if c.lam.imag != 0.0]
    div = [c for c in unstable if c.lam.imag == 0.0]
    res = FlutterResult(
        q_max=q_max,
        V=model.V,
        b=model.b,
        q_f=None,
        omega_f=None,
        mode=None,
        divergence_q=None,
        crossings=crossings,
        critical=None,
        sweep=sw,
        pencil=pencil,
        G=G,
    )
    res.eig_refine = EIG_COUNT.n - n0
    if sw.unstable_at_start:
        # Unstable already at the smallest q analysed: the closed loop flutters as q -> 0.
        r = sw.unstable_at_start[0]
        lam0 = sw.lam[0, r]
        res.unstable_at_start = True
        res.q_f = 0.0
        res.omega_f = float(abs(lam0.imag))
        res.crossings = [
            Crossing(0.0, complex(lam0), sw.points[0].X[:, r], sw.points[0].Y[:, r], sw.dlam[0, r], "unstable", r)
        ] + crossings
        return res
    if flut:
        c = min(flut, key=lambda c: c.t)
        res.q_f, res.omega_f, res.critical = float(c.t), float(abs(c.lam.imag)), c
        res.mode = _dominant_mode(pencil, c.x)
    if div:
        res.divergence_q = float(min(c.t for c in div))
    return res


def matched_flutter(
    model: ASEModel,
    density: float,
    q_max: float,
    G: np.ndarray | None = None,
    rtol: float = 1e-10,
    max_iter: int = 40,
    n_q: int = DEFAULT_N_Q,
) -> FlutterResult:
    """Matched-point flutter at a given density: the airspeed ``V_f`` with ``q_f(V_f) = rho V_f^2/2``.

    The Q(ik) tables depend on k only, so the same fit serves every V. Secant iteration on
    ``h(V) = q_f(V) - rho V^2 / 2`` starting from the case's V; ``q_max`` bounds each search.
    """

    def solve(V: float) -> FlutterResult:
        return flutter(model.with_(V=V), q_max, G=G, n_q=n_q)

    V0 = model.V
    r0 = solve(V0)
    if r0.q_f is None:
        res = r0
        res.density = density
        return res
    V1 = float(np.sqrt(2.0 * r0.q_f / density))
    history = [(V0, r0.q_f)]
    r1 = solve(V1)
    if r1.q_f is None:
        raise ConvergenceError(f"matched point: no flutter below q_max at V = {V1:.6g}")
    history.append((V1, r1.q_f))
    h0 = r0.q_f - 0.5 * density * V0 * V0
    h1 = r1.q_f - 0.5 * density * V1 * V1
    for _ in range(max_iter):
        if abs(V1 - V0) <= rtol * abs(V1) or h1 == 0.0:
            break
        V2 = V1 - h1 * (V1 - V0) / (h1 - h0)
        if not np.isfinite(V2) or V2 <= 0:
            V2 = float(np.sqrt(2.0 * r1.q_f / density))
        r2 = solve(V2)
        if r2.q_f is None:
            raise ConvergenceError(f"matched point: no flutter below q_max at V = {V2:.6g}")
        V0, h0 = V1, h1
        V1, r1 = V2, r2
        h1 = r1.q_f - 0.5 * density * V1 * V1
        history.append((V1, r1.q_f))
    else:
        raise ConvergenceError(f"matched point at density {density:g} did not converge in {max_iter} iterations")
    r1.V_f = V1
    r1.density = density
    r1.history = history
    return r1
