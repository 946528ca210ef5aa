"""Several flight conditions in one design problem (omase.om.multipoint): one ASEDesignGroup per condition in a
ParallelGroup, the gains shared, the worst condition's J as the objective, every condition verified."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
import pytest

from omase.case import load_case
from omase.om import (
    FlightCondition,
    optimise_verified_conditions,
    problem_from_case,
    problem_from_cases,
    verify_conditions,
)
from omase.om.multipoint import conditions_record
from omase_test_support import CASES, fd_check

CASE = CASES / "ase2.yaml"  # two flaps on the pitch rate: two shared gains
GAINS = [("flap_in", "pitch_rate"), ("flap_out", "pitch_rate")]


def _conditions():
    c = load_case(CASE)
    # Two flight conditions at the case's V: q_d 0.8 and 1.2 times the case's, flutter matched at rho = 2 q_d / V^2.
    return [
        FlightCondition(CASE, f"q{i}", q_design=f * c.q_design, density=2 * f * c.q_design / c.V**2)
        for i, f in enumerate((0.8, 1.2))
    ]


def test_each_condition_is_its_own_single_condition_problem():
    """Every condition's outputs are those of problem_from_case at that condition (the path every other test
    checks against references), and J_worst is a KS upper bound of the conditions' J within ln(2)/rho."""
    conds = _conditions()
    p = problem_from_cases(conds, gains=GAINS, worst_rho=50.0)
    p.run_model()
    Js = []
    for c in conds:
        one = problem_from_case(CASE, gains=GAINS, q_design=c.q_design, density=c.density)
        one.run_model()
        for k in ("V_f", "q_f", "FM", "gm_pos_db", "pm_pos_deg", "J"):
            assert np.allclose(p.get_val(f"conditions.{c.name}.{k}"), one.get_val(k), rtol=1e-12), (c.name, k)
        Js.append(float(one.get_val("J")[0]))
    Jw = float(p.get_val("J_worst")[0])
    assert max(Js) <= Jw <= max(Js) + np.log(2) / 50.0
    checks = verify_conditions(p)
    assert set(checks) == {"q0", "q1"} and all(v.ok for v in checks.values())
    rec = conditions_record(p, "test", "start", checks)
    assert [c["name"] for c in rec["conditions"]] == ["q0", "q1"] and rec["verified"]
    assert all(c["q_f_exact"] is not None and "record" in c for c in rec["conditions"])


def test_totals_of_the_worst_case_match_finite_differences():
    p = problem_from_cases(_conditions(), gains=GAINS)
    p.run_model()
    worst, report = fd_check(p, ["J_worst", "conditions.q0.FM", "conditions.q1.gm_pos_db"], ["G"])
    assert worst <= 1.0, report


def test_conditions_must_share_the_layout():
    with pytest.raises(ValueError, match="actuators and sensors"):
        problem_from_cases([FlightCondition(CASE), FlightCondition(CASES / "ase.yaml")])
    with pytest.raises(ValueError, match="fm_bound is an option of one flight condition"):
        problem_from_cases(_conditions(), gains=GAINS, fm_bound=True)


def test_slsqp_designs_for_every_condition_and_verifies_each():
    """SLSQP over two flight conditions at the case's V (q_d 0.8 and 1.2 times the case's): the final design meets
    FM >= 0.44 and GM >= 6 dB at both, every condition is verified, both are cleared by the rule of omase analyse,
    and J_worst fell. (Fixed-V conditions keep this test short; the matched ones are the other tests'.)"""
    c = load_case(CASE)
    conds = [FlightCondition(CASE, f"q{i}", q_design=f * c.q_design) for i, f in enumerate((0.8, 1.2))]
    p0 = problem_from_cases(conds, gains=GAINS)
    p0.run_model()
    J0 = float(p0.get_val("J_worst")[0])
    res = optimise_verified_conditions(
        conds,
        lambda: om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=40, tol=1e-9, disp=False),
        gains=GAINS,
        constraints={"FM": {"lower": 0.44}, "gm_pos_db": {"lower": 6.0}},
    )
    assert res.verified, res.rounds
    p = res.problem
    assert float(p.get_val("J_worst")[0]) < J0
    for cond in conds:
        assert p.get_val(f"conditions.{cond.name}.FM")[0] >= 0.44 - 1e-6
        assert np.all(p.get_val(f"conditions.{cond.name}.gm_pos_db") >= 6.0 - 1e-6)
    rec = conditions_record(p, "test", "designed", res.verifications, res.optimality)
    assert rec["verified"] and rec["cleared"] and all(x["q_f_exact"] is not None for x in rec["conditions"])


def test_a_mass_case_is_the_case_with_its_generalized_mass_changed():
    """FlightCondition(dMs=...): that condition is the case with Ms + dMs (problem_from_case on such a case gives
    the same outputs), the other condition keeps the case's mass; its exact check is of the heavier wing."""
    from dataclasses import replace

    c = load_case(CASE)
    dMs = np.diag([0.2 * c.Ms[0, 0], 0.0])  # 20 % more plunge mass
    conds = [FlightCondition(CASE, "light"), FlightCondition(CASE, "heavy", dMs=dMs)]
    p = problem_from_cases(conds, gains=GAINS)
    p.run_model()
    heavy = problem_from_case(replace(c, Ms=c.Ms + dMs), gains=GAINS)
    heavy.run_model()
    light = problem_from_case(CASE, gains=GAINS)
    light.run_model()
    for k in ("q_f", "FM", "gm_pos_db", "J"):
        assert np.allclose(p.get_val(f"conditions.heavy.{k}"), heavy.get_val(k), rtol=1e-12), k
        assert np.allclose(p.get_val(f"conditions.light.{k}"), light.get_val(k), rtol=1e-12), k
    assert not np.allclose(p.get_val("conditions.heavy.q_f"), p.get_val("conditions.light.q_f"))
    checks = verify_conditions(p)
    assert checks["heavy"].q_f_exact != checks["light"].q_f_exact
