"""The constrained steepest-descent step: the paper's steepest descent with requirements held.

The paper's design procedure steps a length ``s`` along the negative normalised gradient of J and halves ``s``
when J rises. With constraints ``c_i(x) >= 0`` (the clearance requirements, in the driver's scaled units) the step
is the one closest to the paper's step that meets the linearised constraints,

    delta = argmin ||delta + s grad f / |grad f| ||^2   subject to   a_i . delta >= b_i,

with ``b_i = -c_i`` (go no further than the linearised requirement) but at most ``s |a_i|`` of restoration for a
violated one, so that a halved step also halves how far a violated requirement is pushed back; an equality asks
``a_j . delta = -h_j`` within the same cap. Without constraints this is the paper's step; where a requirement
holds it, Rosen's gradient projection. It is found from its dual, a bound-constrained least-squares problem in the
multipliers (``delta = -s grad f / |grad f| + A^T lambda``, ``lambda >= 0`` for inequalities). A trial step is
judged on the exact (L1) penalty merit ``f + mu sum max(0, -c_i) + mu sum |h_j|`` with ``mu`` above every
multiplier of f, so that a step which lowers the merit is progress towards a constrained minimum and the
step-halving rule keeps its meaning (the caller keeps ``mu`` from growing smaller during a run, so the merit falls
monotonically and the descent cannot cycle across a requirement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

MERIT_FACTOR = 10.0  # mu = 10 x the largest multiplier: above every multiplier, so the L1 merit is exact


@dataclass
class Step:
    """A trial step ``delta``, the multipliers of f's gradient on the constraints and the merit weight ``mu``."""

    delta: np.ndarray
    multipliers: np.ndarray
    mu: float


def descent_step(
    grad_f: np.ndarray,
    c: np.ndarray,
    A: np.ndarray,
    step: float,
    equality: np.ndarray | None = None,
) -> Step:
    """The constrained steepest-descent step of length at most about ``step`` (see the module).

    Parameters
    ----------
    grad_f : (n,) gradient of the objective (nonzero).
    c : (m,) constraint values in ``c >= 0`` form (equalities: ``h``, to be zero).
    A : (m, n) their gradients.
    step : the paper's step length ``s`` (driver-scaled).
    equality : (m,) bool, True for an equality constraint.
    """
    g = np.asarray(grad_f, float).ravel()
    gn = float(np.linalg.norm(g))
    p = -step * g / gn  # the paper's step
    c = np.asarray(c, float).ravel()
    A = np.asarray(A, float).reshape(c.size, g.size)
    eq = np.zeros(c.size, bool) if equality is None else np.asarray(equality, bool).ravel()
    an = np.linalg.norm(A, axis=1)
    keep = an > 0
    # The merit weight bounds every multiplier a single constraint could need (|grad f| / |a_i|), so that a step
    # across a requirement from its feasible side is judged by it before the requirement is active.
    mu0 = float(np.max(gn / an[keep])) if np.any(keep) else 0.0
    if not np.any(keep):
        return Step(p, np.zeros(c.size), mu0)
    Ak, ck, ek, cap = A[keep], c[keep], eq[keep], step * an[keep]
    b = np.where(ek, np.clip(-ck, -cap, cap), np.minimum(-ck, cap))
    if np.all(~ek & (Ak @ p >= b)):  # the paper's step meets every linearised requirement
        return Step(p, np.zeros(c.size), mu0)
    # Dual: minimise 1/2 l^T M l - l^T (A p_neg + b) with p_neg = -p, M = A A^T, through a Cholesky factor of M
    # (a tiny ridge keeps it positive definite when constraint gradients are dependent).
    M = Ak @ Ak.T
    M = M + np.eye(M.shape[0]) * 1e-12 * max(np.trace(M), 1e-300)
    L = np.linalg.cholesky(M)
    rhs = b - Ak @ p
    lb = np.where(ek, -np.inf, 0.0)
    lam = lsq_linear(L.T, np.linalg.solve(L, rhs), bounds=(lb, np.full(lb.size, np.inf)), method="bvls").x
    delta = p + Ak.T @ lam
    multipliers = np.zeros(c.size)
    multipliers[keep] = lam * gn / step  # multipliers of grad f (the step problem is scaled by s / |grad f|)
    return Step(delta, multipliers, max(mu0, MERIT_FACTOR * float(np.max(np.abs(multipliers)))))


def merit(f: float, c: np.ndarray, mu: float, equality: np.ndarray | None = None) -> float:
    """The exact L1 penalty merit ``f + mu (sum of inequality violations + sum |h_j|)``."""
    c = np.asarray(c, float).ravel()
    eq = np.zeros(c.size, bool) if equality is None else np.asarray(equality, bool).ravel()
    return float(f + mu * (np.sum(np.maximum(0.0, -c[~eq])) + np.sum(np.abs(c[eq]))))
