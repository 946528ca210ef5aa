"""The drivers of the AFW-like studies, set to converge: SLSQP's tolerance and iteration limit, and the
first-order check every report shows beside a design it calls optimal.

SLSQP's ``tol`` is its accuracy on the (scaled) objective: 1e-9 takes J and the active constraints to the
digits the reports print (a looser 1e-4 stopped the minimum-J run where dJ/dG4 = +11 with no bound active).
The design variables and constraints are scaled in ``problem_from_case`` (gains by their bound, margins by
their requirement), so one tolerance serves gains, gauges and filter frequencies. The iteration limit is a
guard, not a stopping rule: a run that reaches it is reported as not converged, with its KKT residual (each
SLSQP iteration here costs about five evaluations of flutter, margins and gradients, 1 s each; 30 per round, with
up to three refits of the fit, keeps `omase design` within the hour on two cores, and a run that needs more is
said to be unconverged rather than called optimal).
"""

from __future__ import annotations

import openmdao.api as om

SLSQP_TOL = 1e-9
SLSQP_MAXITER = 30


def slsqp(maxiter: int = SLSQP_MAXITER) -> om.ScipyOptimizeDriver:
    """SLSQP as every study runs it."""
    return om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=maxiter, tol=SLSQP_TOL, disp=False)


def optimality_cell(opt) -> str:
    """A report's cell for the first-order check of a final design: a converged residual as its bound (its
    round-off digits differ between machines), an unconverged one with its size."""
    from omase.optimality import KKT_TOL

    if opt is None:
        return "not checked"
    if opt.converged:
        return f"yes (KKT < {KKT_TOL:g})"
    if opt.kkt is None:
        return "NO"
    return f"NO (KKT {opt.kkt:.0e}" + (f", infeasible by {opt.feasibility:.0e}" if opt.feasibility > 1e-4 else "") + ")"


# J's GM_m (Eq. 43) as the KS lower bound of the gain margins, rho per dB: at most ln(2)/rho = 0.07 dB below the
# smaller of two. The paper's min has a kink where two margins are equal (GM_2 = GM_4 at its minimum-J designs):
# an optimum there has no zero gradient for a first-order check to show, and SLSQP creeps along the kink.
GM_KS_RHO = 10.0


# The clearance requirements of docs/conventions.md as optimiser constraints (FM of the lowest instability of any
# kind; the margins of every designed loop).
REQUIREMENTS = {
    "FM": {"lower": 0.44},
    "gm_pos_db": {"lower": 6.0},
    "gm_neg_db": {"upper": -6.0},
    "pm_pos_deg": {"lower": 60.0},
    "pm_neg_deg": {"upper": -60.0},
}


def jump_along_descent(prob, step: float = 1e-3, unit: str = "psi") -> str | None:
    """Why no first-order condition can hold where a driver stopped: the lowest instability a tiny step along the
    descent direction away (``step`` in the driver's scaled design variables, the objective's negative gradient with
    the equality constraints' directions removed), when it is lower than here by more than a smooth function could
    move (a lightly damped mode touching the imaginary axis below the current instability makes FM, and J with it,
    jump). None when nothing jumps. The problem is left at its design."""
    import numpy as np

    dvs = prob.model.get_design_vars(recurse=True, get_sizes=True)
    objs = list(prob.model.get_objectives(recurse=True))
    if not dvs or not objs:  # a problem without a driver's variables (a design kept from an earlier round)
        return None
    obj = objs[0]
    eqs = [n for n, m in prob.model.get_constraints(recurse=True).items() if m.get("equals") is not None]
    tot = prob.compute_totals(of=[obj, *eqs], wrt=list(dvs), return_format="array", driver_scaling=True)
    g, A = tot[0], tot[1:]
    if A.size:
        g = g - A.T @ np.linalg.lstsq(A @ A.T, A @ g, rcond=None)[0]
    if not np.linalg.norm(g):
        return None
    d = -g / np.linalg.norm(g)
    here = {n: np.array(prob.get_val(n), float) for n in dvs}  # G, p_struct, law: promoted names
    q0, kind0 = _lowest(prob)
    i = 0
    for n, m in dvs.items():
        v = here[n].copy()
        flat = v.reshape(-1)
        idx = m["indices"].as_array() if m.get("indices") is not None else np.arange(flat.size)
        scaler = m["total_scaler"] if m["total_scaler"] is not None else 1.0
        flat[idx] += step * d[i : i + idx.size] / np.broadcast_to(np.asarray(scaler, float), idx.shape)
        i += idx.size
        prob.set_val(n, v)
    prob.run_model()
    q1, kind1 = _lowest(prob)
    for n, v in here.items():
        prob.set_val(n, v)
    prob.run_model()
    if q1 >= q0 * (1 - 1e-2):  # a smooth q_inst moves by O(step) = 1e-3 of itself, not 1 %
        return None
    return (
        f"the minimum lies where another root reaches the imaginary axis: a step of {step:g} (scaled) along the "
        f"descent direction moves the lowest instability from {q0:.4g} {unit} ({kind0}) to {q1:.4g} {unit} ({kind1}), "
        "so J jumps "
        "there and no first-order condition can hold (the KS damping constraint, ks.md, is the smooth way to keep "
        "such a root away)"
    )


def _lowest(prob) -> tuple[float, str]:
    """The problem's lowest instability (q_inst) and its kind, as a report names it."""
    q, q_f = float(prob.get_val("q_inst")[0]), float(prob.get_val("q_f")[0])
    return q, ("divergence" if q < q_f else f"flutter at {float(prob.get_val('omega_f')[0]):.1f} rad/s")
