"""The paper's steepest-descent driver and SLSQP with the roll requirement as a constraint."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
import pytest

from omase.om import SteepestDescentDriver, problem_from_case
from omase_test_support import CASES, load_script

SPEC = dict(
    gains=[("flap_in", "pitch_rate"), ("flap_out", "pitch_rate")],
    dependent="flap_in",
    roll={"r": [-1.0, 0.0]},
    struct={"k_pitch": {"Ks": [[1, 1]]}},
    loops=[(0, 0), (1, 0)],
    struct_bounds=(0.9, 1.1),
)


def test_steepest_descent_improves_J_keeps_bounds_and_records(tmp_path):
    rec = tmp_path / "sd.sql"
    drv = SteepestDescentDriver(maxiter=8, disp=False)
    p = problem_from_case(CASES / "ase2.yaml", driver=drv, recorder=str(rec), **SPEC)
    p.run_model()
    J0 = p.get_val("J")[0]
    L_req = p.model.ase.gains.options["L_req"]
    p.run_driver()
    J1 = p.get_val("J")[0]
    assert J1 < J0
    hist = drv.history
    assert hist[0][3] == 0.01  # the paper's initial step
    accepted = [h[2] for h in hist if h[4]]
    assert all(b <= a for a, b in zip(accepted, accepted[1:]))  # accepted J never rises
    assert hist[0][5] == hist[0][2]  # the start: expected = calculated
    for _, x, _, _, _, _ in hist:
        assert np.all(np.abs(x[:1]) <= 0.16) and 0.9 <= x[1] <= 1.1  # gains then p_struct, within bounds
    rejected = [i for i, h in enumerate(hist) if not h[4]]
    for i in rejected:  # a rejected step halves the next one
        if i + 1 < len(hist):
            assert hist[i + 1][3] == pytest.approx(0.5 * hist[i][3])
    assert p.get_val("roll_moment")[0] == pytest.approx(L_req, rel=1e-12)  # Eq. 40 along the path
    cases = om.CaseReader(str(rec)).list_cases("driver", out_stream=None)
    assert len(cases) >= len(hist)  # every evaluated point is recorded


def test_slsqp_with_roll_constraint_improves_J():
    spec = dict(SPEC, roll_constraint=True)
    drv = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=30, tol=1e-6, disp=False)
    p = problem_from_case(CASES / "ase2.yaml", driver=drv, **spec)
    p.run_model()
    J0 = p.get_val("J")[0]
    L_req = p.model.ase.gains.options["L_req"]
    p.run_driver()
    assert p.get_val("J")[0] < J0 - 0.05
    assert p.get_val("roll_moment")[0] == pytest.approx(L_req, rel=1e-6)
    assert np.all(np.abs(p.get_val("G")) <= 0.16 + 1e-12)


def test_steepest_descent_reaches_the_minimum_of_a_quadratic():
    """f = (x - 3)^2 + 10 (y + 1)^2 from (0, 0): the minimum (3, -1) needs the gradient of every new point
    (a direction kept from the start would stall off the valley floor)."""
    p = om.Problem(reports=None)
    p.model.add_subsystem("f", om.ExecComp("f = (x - 3)**2 + 10 * (y + 1)**2"), promotes=["*"])
    p.model.add_design_var("x", lower=-10.0, upper=10.0)
    p.model.add_design_var("y", lower=-10.0, upper=10.0)
    p.model.add_objective("f")
    p.driver = SteepestDescentDriver(maxiter=2000, step=0.5, step_tol=1e-9, disp=False)
    p.setup()
    p.run_driver()
    assert p.driver.result.success, p.driver.message
    assert p.get_val("x")[0] == pytest.approx(3.0, abs=1e-4) and p.get_val("y")[0] == pytest.approx(-1.0, abs=1e-4)


def _exact_q_f(prob):
    """The exact frequency-domain flutter point of the problem's current design (its structure and gains, the
    case's tables): omase.om.verify_design."""
    from omase.om import verify_design

    return verify_design(prob).q_f_exact


# ase2 at q_d = 75 kPa, beyond the nominal design's flutter point (62.7 kPa): unstable at the start, every output
# with a slope back to stability. Within +-10 % pitch stiffness no stable design exists; within 0.5..2 one does.
UNSTABLE = dict(SPEC, q_design=75000.0)


def test_steepest_descent_from_an_unstable_start_fails_with_the_reason_when_no_stable_design_is_reachable():
    drv = SteepestDescentDriver(maxiter=40, disp=False)
    p = problem_from_case(CASES / "ase2.yaml", driver=drv, **UNSTABLE)
    p.run_model()
    FM0 = p.get_val("FM")[0]
    assert FM0 < 0
    p.run_driver()
    assert not drv.result.success and "unstable at q_d" in drv.message
    assert p.get_val("FM")[0] > FM0  # it moved towards stability
    assert _exact_q_f(p) < 75000.0  # the exact solution agrees: still flutters below q_d


@pytest.mark.parametrize("driver", ["steepest descent", "SLSQP"])
def test_drivers_from_an_unstable_start_reach_a_stable_design(driver):
    spec = dict(UNSTABLE, struct_bounds=(0.5, 2.0))
    if driver == "SLSQP":
        drv = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=40, disp=False)
        spec |= dict(roll_constraint=True, constraints={"FM": {"lower": 0.0}})
    else:
        drv = SteepestDescentDriver(maxiter=40, disp=False)
    p = problem_from_case(CASES / "ase2.yaml", driver=drv, **spec)
    p.run_driver()
    assert p.get_val("FM")[0] > 0 and np.all(p.get_val("gm_pos_db") > 0)
    q_f = _exact_q_f(p)
    assert q_f is None or q_f > 75000.0  # stable at q_d in the exact solution too (None: no flutter below q_max)


def test_slsqp_from_an_unstable_start_reports_an_infeasible_problem():
    drv = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=40, disp=False)
    spec = dict(UNSTABLE, roll_constraint=True, constraints={"FM": {"lower": 0.0}})
    p = problem_from_case(CASES / "ase2.yaml", driver=drv, **spec)
    p.run_driver()
    assert not drv.result.success and p.get_val("FM")[0] < 0


@pytest.mark.parametrize("driver", ["steepest descent", "SLSQP"])
def test_afw_like_start_law_unstable_at_q_d_is_left_for_a_stable_design(driver):
    """The AFW-like start law flutters at 0.86 psi < q_d = 1.5 psi (like the paper's AFW, 1.382 psi)."""
    from omase.case import load_case
    from omase_test_support import ROOT

    gen = load_script(ROOT / "cases" / "afw_like" / "generate.py", "afw_like_generate")
    case = load_case(ROOT / "cases" / "afw_like" / "afw_like.yaml")
    spec = dict(
        gains=[("TE_in", "roll_rate"), ("TE_out", "roll_rate")],
        dependent="TE_in",
        roll=gen.roll_spec(case),
        loops=[(1, 0), (3, 0)],
    )
    if driver == "SLSQP":
        drv = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=20, disp=False)
        spec |= dict(roll_constraint=True, constraints={"FM": {"lower": 0.0}})
    else:
        # The paper's step, 0.01 in gain units: problem_from_case scales the gains by their bound (0.16).
        drv = SteepestDescentDriver(maxiter=40, step=0.01 / 0.16, disp=False)  # converges in 17
    p = problem_from_case(case, driver=drv, **spec)
    p.run_model()
    assert p.get_val("FM")[0] < 0
    p.run_driver()
    assert drv.result.success, getattr(drv, "message", "")
    assert p.get_val("FM")[0] > 0 and np.all(p.get_val("gm_pos_db") > 0)
    assert _exact_q_f(p) > case.q_design


@pytest.mark.parametrize(
    "y_upper, equality, optimum",
    [
        (0.8, False, (1.5, 0.5)),  # x + y <= 2 active, multiplier 1
        (0.3, False, (1.7, 0.3)),  # x + y <= 2 and the bound y <= 0.3 active
        (0.8, True, (1.5, 0.5)),  # with x - y = 1 as an equality: the same point, both active
    ],
)
def test_steepest_descent_holds_constraints_to_the_constrained_minimum(y_upper, equality, optimum):
    """min (x - 2)^2 + (y - 1)^2 subject to x + y <= 2 from an infeasible start (4, 3): the closed-form minima."""
    from omase.om.optimality import driver_optimality

    p = om.Problem(reports=None)
    p.model.add_subsystem("f", om.ExecComp(["f = (x - 2)**2 + (y - 1)**2", "g = x + y", "h = x - y"]), promotes=["*"])
    p.model.add_design_var("x", lower=-5.0, upper=5.0)
    p.model.add_design_var("y", lower=-5.0, upper=y_upper)
    p.model.add_objective("f")
    p.model.add_constraint("g", upper=2.0)
    if equality:
        p.model.add_constraint("h", equals=1.0)
    p.driver = SteepestDescentDriver(maxiter=500, step=0.5, step_tol=1e-8, disp=False)
    p.setup()
    p.set_val("x", 4.0)
    p.set_val("y", 3.0)
    p.run_driver()
    assert p.driver.result.success, p.driver.message
    # the step tolerance 1e-8 leaves the point within ~1e-7 of the minimum (1.5e-8 seen)
    assert p.get_val("x")[0] == pytest.approx(optimum[0], abs=1e-6)
    assert p.get_val("y")[0] == pytest.approx(optimum[1], abs=1e-6)
    assert driver_optimality(p).converged


def test_steepest_descent_with_a_requirement_reaches_the_slsqp_minimum():
    """ase2 with FM >= 0.575 (active: FM 0.568 at the plain minimum of J): the constrained steepest descent
    (G2 free, G1 dependent on the roll requirement) ends where SLSQP does (both gains free, the roll requirement
    an equality), a first-order optimum of the full solver's totals."""
    from omase.om.optimality import driver_optimality
    from omase_test_support import ASE2_SPEC

    req = {"FM": {"lower": 0.575}}
    slsqp = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=100, tol=1e-10, disp=False)
    ref = problem_from_case(CASES / "ase2.yaml", driver=slsqp, constraints=req, **ASE2_SPEC)
    ref.run_driver()
    drv = SteepestDescentDriver(maxiter=200, step_tol=1e-6, disp=False)
    p = problem_from_case(CASES / "ase2.yaml", driver=drv, constraints=req, **dict(ASE2_SPEC, roll_constraint=False))
    p.run_driver()
    assert drv.result.success, drv.message
    assert p.get_val("FM")[0] == pytest.approx(0.575, abs=1e-6)
    # G2 within 1e-6 of SLSQP's (step_tol 1e-6 of the scaled gain, 0.16e-6 rad/(rad/s); 2e-8 seen)
    assert p.get_val("G_closed").ravel()[1] == pytest.approx(ref.get_val("G_closed").ravel()[1], abs=1e-6)
    assert p.get_val("J")[0] == pytest.approx(ref.get_val("J")[0], rel=1e-6)
    assert driver_optimality(p).converged
