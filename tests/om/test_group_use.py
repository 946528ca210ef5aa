"""The design group built directly, as a user would (the README's multipoint pattern): no silent defaults, a
zero gain handled, driver errors as messages, the exact check found wherever the group sits."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
import pytest

from omase.analysis import model_of
from omase.case import load_case
from omase.om import ASEDesignGroup, SteepestDescentDriver, problem_from_case, verify_design
from omase.stability.flutter import flutter
from omase.stability.margins import margins
from omase_test_support import CASES, ROOT


def test_group_from_a_case_equals_the_core_analysis():
    """ASEDesignGroup(case=...) takes the model, q_max, q_design and units from the case: the core's answers."""
    case = load_case(CASES / "ase.yaml")
    prob = om.Problem(reports=None)
    prob.model.add_subsystem("wing", ASEDesignGroup(case=CASES / "ase.yaml"))
    prob.setup()
    prob.run_model()
    m = model_of(case)
    assert prob.get_val("wing.q_f")[0] == pytest.approx(flutter(m, case.q_max).q_f, rel=1e-12)
    assert prob.get_val("wing.gm_pos_db")[0] == pytest.approx(margins(m, case.q_design).loops[0].gm_pos.value, 1e-12)
    assert prob.get_val("wing.FM")[0] > 0


def test_group_without_q_design_refuses_by_name():
    """A group given a model but no design dynamic pressure: the first evaluation names q_design, no FM of a
    made-up q_d = 1; the structure defaults to the model's matrices, not ones."""
    case = load_case(CASES / "ase.yaml")
    m = model_of(case)
    prob = om.Problem(reports=None)
    prob.model.add_subsystem("wing", ASEDesignGroup(model=m, q_max=float(case.q_max)))
    prob.setup()
    assert np.array_equal(prob.get_val("wing.Ks_gen"), m.Ks) and np.array_equal(prob.get_val("wing.Ms_gen"), m.Ms)
    with pytest.raises(om.AnalysisError, match="'q_design' is not set"):
        prob.run_model()
    prob.set_val("wing.q_design", case.q_design)
    prob.run_model()
    assert prob.get_val("wing.q_f")[0] == pytest.approx(flutter(m, case.q_max).q_f, rel=1e-12)


def test_group_needs_a_model_or_a_case():
    prob = om.Problem(reports=None)
    prob.model.add_subsystem("wing", ASEDesignGroup())
    with pytest.raises(ValueError, match="option 'case'"):
        prob.setup()


def test_verify_design_finds_the_group_under_any_name():
    prob = om.Problem(reports=None)
    prob.model.add_subsystem("wing", ASEDesignGroup(case=CASES / "ase.yaml"))
    prob.setup()
    prob.run_model()
    v = verify_design(prob)
    assert v.ok and v.q_f_exact == pytest.approx(prob.get_val("wing.q_f")[0], rel=1e-2)
    prob2 = om.Problem(reports=None)
    prob2.model.add_subsystem("a", ASEDesignGroup(case=CASES / "ase.yaml"))
    prob2.model.add_subsystem("b", ASEDesignGroup(case=CASES / "ase2.yaml"))
    prob2.setup()
    prob2.run_model()
    with pytest.raises(ValueError, match="2 ASEDesignGroup"):
        verify_design(prob2)
    assert verify_design(prob2, group="b").ok


def test_disk_margins_with_a_zero_gain_loop():
    """The AFW-like start law has G1 = G3 = G4 = 0: disk={} over all four loops runs (a loop with no gain has
    L = 0, S = 1 and the largest balanced disk, alpha = 2 / (1 + skew) = 2), as MarginsComp copes."""
    case = load_case(ROOT / "cases" / "afw_like" / "afw_like.yaml")
    p = problem_from_case(case, loops=[(0, 0), (1, 0), (2, 0), (3, 0)], disk={})
    p.set_val("G", np.array([[0.0], [-0.0624076], [0.0], [-0.0321134]]))  # a stable law at q_d
    p.run_model()
    a = p.get_val("disk_alpha")
    assert a[0] == pytest.approx(2.0, rel=1e-9) and a[2] == pytest.approx(2.0, rel=1e-9)
    assert 0 < a[1] < 2 and 0 < a[3] < 2


def test_steepest_descent_reports_an_analysis_error_as_a_failure():
    """A design the model refuses (here q_design never set): the driver fails with the message, no traceback."""
    case = load_case(CASES / "ase.yaml")
    prob = om.Problem(reports=None)
    prob.model.add_subsystem("wing", ASEDesignGroup(model=model_of(case), q_max=float(case.q_max)), promotes=["*"])
    prob.model.add_design_var("G", lower=-0.1, upper=0.1)
    prob.model.add_objective("J")
    prob.driver = SteepestDescentDriver(maxiter=5, disp=False)
    prob.setup()
    prob.run_driver()
    assert not prob.driver.result.success and "q_design" in prob.driver.message


def test_fm_bound_needs_q_design_and_the_objective():
    """fm_bound bounds the FM of J: without q_d (a flutter-only case) or without a loop (no J) it is refused by name."""
    from omase.errors import CaseError

    case = load_case(CASES / "ase.yaml")
    case.q_design = None
    drv = om.ScipyOptimizeDriver(optimizer="SLSQP")
    with pytest.raises(CaseError, match="analysis.q_design.*fm_bound"):
        problem_from_case(case, driver=drv, gains=[(0, 0)], fm_bound=True)
    with pytest.raises(ValueError, match="fm_bound bounds the FM of J"):
        problem_from_case(CASES / "ase.yaml", driver=drv, gains=[(0, 0)], fm_bound=True, loops=[])
