"""A dynamic control law in OpenMDAO: the filter parameters are an input of StateSpaceComp (complex-step
partials), every output's total derivative with respect to them is the finite difference of the whole
problem, and a driver designs them with the gains, the final design verified."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
import pytest
from openmdao.utils.assert_utils import assert_check_partials

from omase.analysis import model_of
from omase.case import load_case
from omase.om import StateSpaceComp, problem_from_case, verify_design
from omase.statespace import model_inputs
from omase_test_support import CASES, fd_check

CASE = CASES / "ase_filtered.yaml"
MATRIX = CASES / "ase_matrix.yaml"  # the law as matrices Ac, Bc, Cc, Dc, one compensator for two actuators


@pytest.mark.parametrize("path", [CASE, MATRIX], ids=["filter chain", "matrices"])
def test_statespace_partials_with_respect_to_the_filter_parameters_are_exact(path):
    m = model_of(load_case(path))
    p = om.Problem(reports=None)
    p.model.add_subsystem("c", StateSpaceComp(model=m), promotes=["*"])
    p.setup(force_alloc_complex=True)
    for k, v in model_inputs(m).items():
        p.set_val(k, v)
    p.run_model()
    if path == CASE:
        assert np.array_equal(p.get_val("law"), [600.0, 0.7])  # the roll-off's omega and zeta
    else:
        assert np.array_equal(p.get_val("law"), np.concatenate([np.ravel(x) for x in m.law.matrices]))
    data = p.check_partials(out_stream=None)
    assert ("F0", "law") in data["c"] and ("Cv", "law") in data["c"]
    assert_check_partials(data, atol=1e-8, rtol=1e-10)  # complex step: exact to round-off


@pytest.mark.parametrize("path", [CASE, MATRIX], ids=["filter chain", "matrices"])
def test_totals_with_respect_to_the_filter_parameters_match_finite_differences(path):
    p = problem_from_case(path, disk={})
    p.run_model()
    of = ["q_f", "omega_f", "FM", "gm_pos_db", "pm_pos_deg", "pm_neg_deg", "J", "disk_alpha", "disk_alpha_min"]
    if path == CASE:
        worst, report = fd_check(p, of, ["law", "G", "sensor_c", "q_design"])
    else:  # one entry of each matrix through the chain (every entry against FD of the core: test_control_law.py)
        n = [x.size for x in load_case(path).law.matrices]
        first = np.cumsum([0, *n[:-1]])
        worst, report = fd_check(p, of, ["law", "q_design"], entries={"law": first + 1})
    assert worst <= 1.0, report


def test_slsqp_designs_the_gain_and_the_filter_together():
    drv = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=40, disp=False)
    p = problem_from_case(CASE, driver=drv, gains=[("flap", "pitch_rate")], law=True, law_bounds=(0.5, 2.0))
    p.run_model()
    J0 = p.get_val("J")[0]
    p.run_driver()
    assert drv.result.success and p.get_val("J")[0] < J0 - 0.1
    law = p.get_val("law")
    assert np.all(law >= 0.5 * np.array([600.0, 0.7]) - 1e-9) and np.all(law <= 2.0 * np.array([600.0, 0.7]) + 1e-9)
    v = verify_design(p)
    assert v.ok and v.q_f_exact == pytest.approx(p.get_val("q_f")[0], rel=1e-2)


def test_an_unknown_filter_parameter_is_refused():
    from omase.case import CaseError

    with pytest.raises(CaseError, match="unknown filter parameter"):
        problem_from_case(CASE, driver=om.ScipyOptimizeDriver(), gains=[("flap", "pitch_rate")], law=["law[x].y.z"])


def test_a_roll_requirement_through_a_filter_without_unit_steady_gain_is_refused(tmp_path):
    """Eq. 40 is steady (K(0) = G): refused for a law given as matrices and for a washout in the roll loop."""
    from omase.case import CaseError, save_case
    from omase.control_law import Block, ControlLaw, Loop

    roll = dict(gains=[("flap_in", "pitch_rate"), ("flap_out", "pitch_rate")], roll={"r": [-1.0, 0.0]})
    with pytest.raises(CaseError, match="roll requirement.*matrices"):
        problem_from_case(MATRIX, **roll)
    case = load_case(CASES / "ase2.yaml")
    case.law = ControlLaw([Loop(0, 0, [Block("washout", {"omega": 2.0})])])
    path = save_case(case, tmp_path / "washout.yaml")
    with pytest.raises(CaseError, match="roll requirement.*washout"):
        problem_from_case(path, **roll)
    case.law = ControlLaw([Loop(0, 0, [Block("lowpass2", {"omega": 600.0, "zeta": 0.7})])])
    problem_from_case(save_case(case, tmp_path / "lowpass.yaml"), **roll)  # unit steady gain: accepted
