"""First-order optimality of a final design: the KKT residual a report shows beside the design it calls optimal.

A driver's own exit message ("Optimization terminated successfully", "Iteration limit reached") says how it
stopped, not whether the point satisfies the first-order conditions. :func:`kkt_residual` measures them at the
point, in the driver's scaled variables: with the active set (equality constraints, inequalities and bounds
within ``active_tol`` of their limit), the multipliers that best satisfy stationarity

    grad f = sum_j nu_j grad h_j + sum_i mu_i grad g_i,     mu_i >= 0 (each active inequality, g_i >= 0 form),

are found by bounded linear least squares, and the residual ``||grad f - A^T lambda||_inf`` is the projected
gradient (for bounds alone it is exactly the norm of the projected gradient). A design is ``converged`` when
the residual is below ``kkt_tol`` and no constraint is violated by more than ``feas_tol`` (scaled units).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import lsq_linear

KKT_TOL = 1e-3  # scaled objective per scaled variable: J to ~1e-4 over a step of 0.1 of a variable's range
FEAS_TOL = 1e-4  # scaled constraint violation
ACTIVE_TOL = 1e-3  # an inequality or a bound within this (scaled) of its limit is active


@dataclass
class Constraint:
    """One scalar constraint in scaled form: ``value`` and its gradient ``grad``; ``equals`` or ``lower`` /
    ``upper`` (None: absent)."""

    name: str
    value: float
    grad: np.ndarray
    lower: float | None = None
    upper: float | None = None
    equals: float | None = None


@dataclass
class Optimality:
    """The first-order check of a point (the ``optimality`` object of designs.json)."""

    converged: bool
    kkt: float | None
    feasibility: float
    message: str
    active: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {
            "converged": bool(self.converged),
            "kkt": None if self.kkt is None else float(self.kkt),
            "feasibility": float(self.feasibility),
            "active": list(self.active),
            "message": self.message,
        }


def kkt_residual(
    grad_f: np.ndarray,
    x: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    constraints: list[Constraint],
    driver_message: str = "",
    kkt_tol: float = KKT_TOL,
    feas_tol: float = FEAS_TOL,
    active_tol: float = ACTIVE_TOL,
) -> Optimality:
    """The KKT residual of a minimisation at ``x`` (all quantities in the driver's scaled units); ``lower`` and
    ``upper`` are the design-variable bounds (+-inf for none)."""
    grad_f = np.asarray(grad_f, float).ravel()
    x, lower, upper = (np.asarray(a, float).ravel() for a in (x, lower, upper))
    if not np.all(np.isfinite(grad_f)):
        return Optimality(False, None, np.inf, "the objective's gradient is not finite at the final point")
    rows, lb, ub, active = [], [], [], []
    viol = 0.0
    for c in constraints:
        g = np.asarray(c.grad, float).ravel()
        if c.equals is not None:
            viol = max(viol, abs(c.value - c.equals))
            rows.append(g)
            lb.append(-np.inf)
            ub.append(np.inf)
            active.append(f"{c.name} = {c.equals:g}")
            continue
        for lim, sign in ((c.lower, 1.0), (c.upper, -1.0)):
            if lim is None or not np.isfinite(lim):
                continue
            slack = sign * (c.value - lim)  # >= 0 when met
            viol = max(viol, -slack)
            if slack <= active_tol * max(1.0, abs(lim)):
                rows.append(sign * g)  # grad of the g >= 0 form: its multiplier is >= 0
                lb.append(0.0)
                ub.append(np.inf)
                active.append(f"{c.name} {'>=' if sign > 0 else '<='} {lim:g}")
    span = np.where(np.isfinite(upper - lower), upper - lower, 1.0)
    for i in range(x.size):
        for lim, sign, word in ((lower[i], 1.0, "lower"), (upper[i], -1.0, "upper")):
            if np.isfinite(lim) and sign * (x[i] - lim) <= active_tol * max(span[i], 1e-300):
                e = np.zeros(x.size)
                e[i] = sign
                rows.append(e)
                lb.append(0.0)
                ub.append(np.inf)
                active.append(f"design variable {i} at its {word} bound")
    if rows:
        A = np.array(rows).T  # (n, m): grad f ~ A lambda
        sol = lsq_linear(A, grad_f, bounds=(np.array(lb), np.array(ub)), method="bvls")
        r = grad_f - A @ sol.x
    else:
        r = grad_f
    kkt = float(np.max(np.abs(r))) if r.size else 0.0
    ok = kkt <= kkt_tol and viol <= feas_tol
    why = []
    if kkt > kkt_tol:
        why.append(f"KKT residual {kkt:.2e} > {kkt_tol:g}")
    if viol > feas_tol:
        why.append(f"a constraint is violated by {viol:.2e} (scaled) > {feas_tol:g}")
    msg = ("first-order optimal" if ok else "NOT converged: " + "; ".join(why)) + (
        f" (driver: {driver_message})" if driver_message else ""
    )
    return Optimality(ok, kkt, float(viol), msg, active)
