"""Static aeroelastic control effectiveness and the roll requirement (Table 1, Eq. 40-41).

The rolling moment (or any generalized aerodynamic force) per unit control deflection with the
elastic modes in static equilibrium at dynamic pressure q, computed in the modal basis (Karpel's
reference 13). Rigid-body coordinates (the roll angle) are held; the elastic coordinates satisfy
``(Ks_ee + q A0_ee) xi_e = -q Ac0_e delta``; the moment on the coordinate combination ``r`` is
``L = -q r^T (As0 xi + Ac0 delta)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Effectiveness:
    """``rigid`` = rigid L_delta/q (nc,), ``elastic`` = L_delta at ``q`` (nc,), and derivatives:
    ``dKs`` (nc, n, n) and ``dq`` (nc,) of the elastic values."""

    q: float
    rigid: np.ndarray
    elastic: np.ndarray
    dKs: np.ndarray
    dq: np.ndarray

    @property
    def effectiveness(self) -> np.ndarray:
        """Elastic over rigid moment at q (the paper's Table 1 column)."""
        return self.elastic / (self.rigid * self.q)


def control_effectiveness(Ks: np.ndarray, A0: np.ndarray, q: float, r: np.ndarray, rigid: list[int]) -> Effectiveness:
    """Rigid and elastic moments per unit deflection of every control surface, with derivatives.

    ``A0`` is the steady aerodynamic matrix ``[As0 Ac0]`` (n, n + nc), ``r`` (n,) the coordinate
    combination whose generalized force is the moment, ``rigid`` the held coordinates.
    """
    n = Ks.shape[0]
    As0, Ac0 = A0[:, :n], A0[:, n:]
    e = np.array([i for i in range(n) if i not in set(rigid)], int)
    r = np.asarray(r)
    Kbar = Ks[np.ix_(e, e)] + q * As0[np.ix_(e, e)]
    rhs = -q * Ac0[e]  # (ne, nc)
    xi_e = np.linalg.solve(Kbar, rhs)  # elastic deflections per unit delta
    a = r @ As0[:, e]  # (ne,) moment per elastic deflection / (-q)
    rigid_per_q = -(r @ Ac0)
    elastic = -q * (a @ xi_e + r @ Ac0)
    # d elastic / d Kbar_kl = q (Kbar^-T a)_k xi_l  (from d xi = -Kbar^-1 dKbar xi)
    lam = np.linalg.solve(Kbar.T, a)
    dKs = np.zeros((Ac0.shape[1], n, n), dtype=np.result_type(Kbar, float))
    for j in range(Ac0.shape[1]):
        dKs[j][np.ix_(e, e)] = q * np.outer(lam, xi_e[:, j])
    # d/dq: explicit q, and through Kbar (dKbar/dq = As0_ee) and rhs (d rhs/dq = -Ac0_e)
    dxi = np.linalg.solve(Kbar, -Ac0[e] - As0[np.ix_(e, e)] @ xi_e)
    dq = -(a @ xi_e + r @ Ac0) - q * (a @ dxi)
    return Effectiveness(q, rigid_per_q, elastic, dKs, dq)


def dependent_gain(G: np.ndarray, L: np.ndarray, L_req: float, dep: int, sensor: int = 0):
    """Gain of actuator ``dep`` that meets ``sum_i G_i L_i = L_req`` (Eq. 40), and its derivatives.

    Returns ``(G_dep, dG_dep/dG (na,), dG_dep/dL (na,))``; the derivatives with respect to the other
    gains are ``-L_i / L_dep``, which makes total derivatives the constrained ones of Eq. 41.
    """
    g = np.asarray(G)[:, sensor]  # complex inputs pass through (complex-step checks)
    L = np.asarray(L)
    others = np.arange(g.size) != dep
    g_dep = (L_req - g[others] @ L[others]) / L[dep]
    dG = np.where(others, -L / L[dep], 0.0)
    dL = np.where(others, -g / L[dep], -g_dep / L[dep])
    return g_dep, dG, dL


def reversal_q(
    Ks: np.ndarray, A0: np.ndarray, r: np.ndarray, rigid: list[int], q_max: float, n: int = 200
) -> list[float | None]:
    """The control-reversal dynamic pressure of every surface: the lowest q in (0, q_max] at which its elastic
    moment per unit deflection changes sign (effectiveness 0), None when it does not reverse there. A grid of
    ``n`` points brackets the sign change, Newton with ``dq`` of :func:`control_effectiveness` refines it to
    relative 1e-12 (bisection where a step leaves the bracket). Where the static-aeroelastic (divergence)
    matrix ``Ks_ee + q As0_ee`` is singular the moment changes sign through a pole, not a reversal: skipped."""
    qs = np.linspace(q_max / n, q_max, n)
    L = np.array([control_effectiveness(Ks, A0, q, r, rigid).elastic for q in qs])
    L0 = control_effectiveness(Ks, A0, 1e-9 * q_max, r, rigid).elastic  # the rigid sign, as q -> 0
    out: list[float | None] = []
    for j in range(L.shape[1]):
        prev = np.r_[L0[j], L[:-1, j]]
        qprev = np.r_[1e-9 * q_max, qs[:-1]]
        hits = np.flatnonzero(np.sign(prev) * np.sign(L[:, j]) < 0)
        found = None
        for k in hits:
            a, b = qprev[k], qs[k]
            fa = prev[k]
            q = 0.5 * (a + b)
            for _ in range(100):
                e = control_effectiveness(Ks, A0, q, r, rigid)
                f, df = e.elastic[j], e.dq[j]
                if np.sign(f) == np.sign(fa):
                    a, fa = q, f
                else:
                    b = q
                step = q - f / df if df != 0 else np.nan
                q_new = step if (np.isfinite(step) and a < step < b) else 0.5 * (a + b)
                if abs(q_new - q) <= 1e-12 * q:
                    q = q_new
                    break
                q = q_new
            # A sign change through a pole (|L| large on both sides) is a divergence of the static problem.
            if abs(control_effectiveness(Ks, A0, q, r, rigid).elastic[j]) < 1e-6 * max(
                abs(L0[j]), np.abs(L[:, j]).max()
            ):
                found = float(q)
                break
        out.append(found)
    return out
