"""The first-order optimality of a problem's current point, from its driver's design variables, constraints and
objective (scaled as the driver sees them): :func:`omase.optimality.kkt_residual` on OpenMDAO's totals."""

from __future__ import annotations

import numpy as np

from ..optimality import Constraint, Optimality, kkt_residual


def driver_optimality(prob, driver_message: str = "") -> Optimality:
    """The KKT residual at the problem's current point (run the model there first): the objective's and every
    constraint's total derivatives with respect to the design variables, in the driver's scaling."""
    drv = prob.driver
    dvs = prob.model.get_design_vars(recurse=True, get_sizes=True)
    cons = prob.model.get_constraints(recurse=True)
    objs = prob.model.get_objectives(recurse=True)
    if not dvs or not objs:
        return Optimality(False, None, 0.0, "no design variables or no objective: nothing to check")
    obj = next(iter(objs))
    of = [obj, *cons]
    wrt = list(dvs)
    J = prob.compute_totals(of=of, wrt=wrt, return_format="dict", driver_scaling=True)
    xv = drv.get_design_var_values(driver_scaling=True)
    cv = drv.get_constraint_values(driver_scaling=True)

    def row(name: str) -> np.ndarray:
        return np.hstack([np.atleast_2d(J[name][w]) for w in wrt])

    x = np.concatenate([np.ravel(xv[w]) for w in wrt])
    lo = np.concatenate([scaled_bounds(dvs[w], "lower", dvs[w]["size"], -np.inf) for w in wrt])
    hi = np.concatenate([scaled_bounds(dvs[w], "upper", dvs[w]["size"], np.inf) for w in wrt])
    rows = {name: row(name) for name in cons}
    constraints = [
        Constraint(
            name if cons[name]["size"] == 1 else f"{name}[{k}]",
            float(np.ravel(cv[name])[k]),
            rows[name][k],
            lower=lo_c,
            upper=hi_c,
            equals=eq,
        )
        for name, k, eq, lo_c, hi_c in scalar_constraints(cons)
    ]
    return kkt_residual(row(obj)[0], x, lo, hi, constraints, driver_message)


def scalar_constraints(cons: dict) -> list[tuple[str, int, float | None, float | None, float | None]]:
    """One ``(name, element, equals, lower, upper)`` per scalar of the constraints ``cons`` (OpenMDAO's
    ``get_constraints`` metadata), in the driver's scaling; None where a bound is absent."""

    def num(a: np.ndarray, k: int) -> float | None:
        return float(a[k]) if np.isfinite(a[k]) else None

    out = []
    for name, meta in cons.items():
        n = meta["size"]
        eq = scaled_bounds(meta, "equals", n, np.nan)
        lo, hi = scaled_bounds(meta, "lower", n, np.nan), scaled_bounds(meta, "upper", n, np.nan)
        for k in range(n):
            e = num(eq, k)
            out.append((name, k, e, None if e is not None else num(lo, k), None if e is not None else num(hi, k)))
    return out


def scaled_bounds(meta: dict, key: str, size: int, absent: float) -> np.ndarray:
    """A bound of a design variable or constraint in the driver's scaling, ``(v + total_adder) total_scaler``
    (OpenMDAO keeps them unscaled, and +-1e30 or None for an absent one), one entry per element."""
    v = meta.get(key)
    if v is None:
        return np.full(size, absent)
    a = np.broadcast_to(np.asarray(v, float).ravel(), (size,)).astype(float)
    adder = np.asarray(meta.get("total_adder") if meta.get("total_adder") is not None else 0.0, float)
    scaler = np.asarray(meta.get("total_scaler") if meta.get("total_scaler") is not None else 1.0, float)
    scaled = (a + adder) * scaler
    return np.where(np.abs(a) >= 1e29, absent, scaled)
