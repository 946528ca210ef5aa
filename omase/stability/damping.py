"""Smooth flutter constraint: KS aggregate of root damping over a grid of dynamic pressures.

An alternative to the flutter dynamic pressure q_f (Eq. 10) as a design constraint. Instead of
finding the lowest crossing, every root's damping indicator ``sigma = Re(lambda)/|lambda|``
(minus the damping ratio) is evaluated at fixed points ``q_k = q_d (1 + FM_req) k / n_q`` and the
Kreisselmeier-Steinhauser function

    KS = sigma_max + ln( sum_jk exp(rho (sigma_jk - sigma_max)) ) / rho

bounds their maximum from above. ``KS <= -zeta_req`` asks every root to keep at least the damping
ratio ``zeta_req`` up to ``q_d (1 + FM_req)``. Oscillatory roots only, as for q_f. No root
finding and no mode tracking: the value and its gradient are smooth through a change of flutter
mechanism, where q_f has a kink. The gradient comes from the same eigen-solutions (Eq. 15 for
every root that carries weight). Like any grid method it can miss a hump mode that is unstable
only between two grid points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..statespace import PENCIL_ARRAYS, Pencil, pencil_eigen_derivatives
from .eigen import eig_lr

RHO = 1000.0  # KS sharpness: overestimates the max by at most ln(n_roots n_q)/rho (0.006 for 400 roots)
N_Q = 24


@dataclass
class DampingKS:
    """KS damping over the grid ``q`` (n_q,); ``sigma`` (n_q, N) per root (NaN: excluded: neutral
    roots at the origin and lower-half-plane conjugates); ``derivatives`` of ``value`` with respect
    to the pencil arrays, ``G`` and ``q_design`` (empty when not asked for)."""

    value: float
    sigma_max: float
    q: np.ndarray
    sigma: np.ndarray
    lam: np.ndarray
    derivatives: dict[str, np.ndarray | float] = field(default_factory=dict)

    @property
    def critical(self) -> tuple[float, complex]:
        """The grid point and root of the largest sigma."""
        k, j = np.unravel_index(np.nanargmax(self.sigma), self.sigma.shape)
        return float(self.q[k]), complex(self.lam[k, j])


def damping_ks(
    pencil: Pencil,
    q_design: float,
    G: np.ndarray,
    fm_req: float = 0.44,
    rho: float = RHO,
    n_q: int = N_Q,
    derivatives: bool = True,
) -> DampingKS:
    """KS of ``sigma = Re(lambda)/|lambda|`` over the closed-loop roots at ``q_k``, k = 1..n_q.

    The grid ends at ``q_d (1 + fm_req)``, the dynamic pressure the flutter-margin requirement
    (Eq. 10) protects, and moves with ``q_design``. Derivatives: ``dsigma = Re(c dlambda)`` with
    ``c = 1/|lambda| - Re(lambda) conj(lambda)/|lambda|^3`` and ``dlambda`` from Eq. 15 with the
    left and right eigenvectors of that root; ``dq_k/dq_d = (1 + fm_req) k/n_q``.
    """
    G = np.asarray(G, float)
    s = np.arange(1, n_q + 1) / n_q
    q = q_design * (1.0 + fm_req) * s
    N = pencil.E0.shape[0]
    sigma = np.full((n_q, N), np.nan)
    lams = np.zeros((n_q, N), complex)
    vecs = []
    for k, qk in enumerate(q):
        lam, X, Y = eig_lr(*pencil.closed(qk, G))
        scale = max(np.max(np.abs(lam)), 1e-300)
        # Oscillatory roots only (upper half-plane): like q_f, the constraint is about flutter; real
        # roots (divergence, roll subsidence and the roll-loop reversal of a free-rolling wing) are not in it.
        keep = lam.imag > 1e-7 * scale
        sigma[k, keep] = lam[keep].real / np.abs(lam[keep])
        lams[k] = lam
        vecs.append((X, Y))
    smax = float(np.nanmax(sigma))
    e = np.where(np.isnan(sigma), 0.0, np.exp(rho * (np.nan_to_num(sigma, nan=-np.inf) - smax)))
    total = e.sum()
    out = DampingKS(float(smax + np.log(total) / rho), smax, q, sigma, lams)
    if not derivatives:
        return out
    w = e / total  # dKS/dsigma_jk
    acc: dict[str, np.ndarray | float] = {n: 0.0 for n in (*PENCIL_ARRAYS, "G")}
    acc["q_design"] = 0.0
    for k, j in zip(*np.nonzero(w > 1e-12)):
        lam = lams[k, j]
        r = abs(lam)
        c = 1.0 / r - lam.real * np.conj(lam) / r**3
        X, Y = vecs[k]
        d = pencil_eigen_derivatives(pencil, q[k], G, lam, X[:, j], Y[:, j])
        for n in (*PENCIL_ARRAYS, "G"):
            acc[n] = acc[n] + w[k, j] * np.real(c * d[n])
        acc["q_design"] += w[k, j] * float(np.real(c * d["q"])) * (1.0 + fm_req) * s[k]
    shapes = {"E0": pencil.E0.shape, "F0": pencil.F0.shape, "B": pencil.B.shape, "Cv": pencil.Cv.shape}
    shapes |= {"Ca": pencil.Ca.shape, "G": G.shape}
    out.derivatives = {n: (np.zeros(shapes[n]) + acc[n]) for n in shapes} | {"q_design": float(acc["q_design"])}
    return out
