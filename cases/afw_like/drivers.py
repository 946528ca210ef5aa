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
