"""The first-order check of a final design (omase.optimality) on problems whose optimum is known in closed form."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
import pytest

from omase.om.optimality import driver_optimality
from omase.optimality import Constraint, kkt_residual


def test_kkt_of_an_equality_constrained_quadratic():
    """min x0^2 + x1^2 s.t. 2 x0 + x1 = 0.1: the optimum (0.04, 0.02) by Lagrange; SLSQP reaches it, a point off
    it on the constraint is not stationary, a point off the constraint is infeasible."""
    p = om.Problem(reports=None)
    p.model.add_subsystem(
        "c", om.ExecComp(["y = 2*x[0] + x[1]", "z = x[0]**2 + x[1]**2"], x=np.zeros(2)), promotes=["*"]
    )
    p.model.add_design_var("x", lower=-0.16, upper=0.16, ref=0.16)
    p.model.add_constraint("y", equals=0.1, ref=2.0)
    p.model.add_objective("z")
    p.driver = om.ScipyOptimizeDriver(optimizer="SLSQP", tol=1e-12, disp=False)
    p.setup()
    p.run_driver()
    assert p.get_val("x") == pytest.approx([0.04, 0.02], abs=1e-8)
    assert driver_optimality(p).converged
    p.set_val("x", [0.03, 0.04])  # on the constraint, not the optimum: residual 2 |x - x*| scaled
    p.run_model()
    opt = driver_optimality(p)
    assert not opt.converged and opt.feasibility < 1e-12 and opt.kkt > 1e-3
    p.set_val("x", [0.04, 0.03])  # off the constraint by 0.01 (0.005 scaled)
    p.run_model()
    opt = driver_optimality(p)
    assert not opt.converged and opt.feasibility == pytest.approx(0.005, rel=1e-9)


def test_bounds_and_inequalities_take_multipliers_of_one_sign():
    """min -x on [0, 1]: x = 1 is optimal (the bound's multiplier is positive); x = 0 is not (the lower bound
    would need a negative one). An active inequality works the same way."""
    assert kkt_residual(np.array([-1.0]), np.array([1.0]), np.array([0.0]), np.array([1.0]), []).converged
    opt = kkt_residual(np.array([-1.0]), np.array([0.0]), np.array([0.0]), np.array([1.0]), [])
    assert not opt.converged and opt.kkt == pytest.approx(1.0)
    g = Constraint("g", 0.5, np.array([1.0]), lower=0.5)  # x >= 0.5 active
    free = (np.array([-np.inf]), np.array([np.inf]))
    assert kkt_residual(np.array([1.0]), np.array([0.5]), *free, [g]).converged  # min x: pushed onto it
    assert not kkt_residual(np.array([-1.0]), np.array([0.5]), *free, [g]).converged  # min -x: leaves it
