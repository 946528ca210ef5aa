"""A requirement met on the state space but missed on the exact values is designed again with its bound moved in."""

from __future__ import annotations

import openmdao.api as om

from omase.case import load_case
from omase.om import optimise_verified
from omase.om.verified import exact_constraint_values
from omase_test_support import ASE2_SPEC, CASES

# FM >= 0.575 is active at the minimum of J on this case (FM 0.568 without it): the 4-lag state space puts FM 6e-4
# above the exact solution of the tabulated Q(ik) there, within the check's tolerance (1 % in q_f).
FM_REQ = 0.575


def _slsqp():
    return om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=100, tol=1e-9, disp=False)


def _run(max_offsets: int):
    res = optimise_verified(
        load_case(CASES / "ase2.yaml"),
        _slsqp,
        max_offsets=max_offsets,
        constraints={"FM": {"lower": FM_REQ}},
        **ASE2_SPEC,
    )
    fm_exact = exact_constraint_values(res.problem, res.verification, ["FM"])["FM"][0]
    return res, fm_exact


def test_an_exact_shortfall_moves_the_bound_and_the_requirement_then_holds_exactly():
    plain, fm_plain = _run(0)
    assert plain.verified and fm_plain < FM_REQ  # verified, yet short of the requirement on the exact values
    res, fm = _run(2)
    assert res.verified and res.optimality.converged
    assert FM_REQ <= fm < FM_REQ + 2e-3  # met exactly, and no further than the shortfall plus its pad
    assert len(res.rounds) == 2 and "FM by" in res.history_lines()[0]  # one offset round, said in the history


def test_a_requirement_the_state_space_misses_too_is_not_offset():
    # GM >= 10 dB cannot be met with the roll requirement (the best is 9.1 dB): SLSQP ends infeasible, and moving
    # the bound would not help; the run says so in one round.
    res = optimise_verified(
        load_case(CASES / "ase2.yaml"), _slsqp, constraints={"gm_pos_db": {"lower": 10.0}}, **ASE2_SPEC
    )
    assert len(res.rounds) == 1 and not res.optimality.converged
