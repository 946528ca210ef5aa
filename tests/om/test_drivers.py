"""The paper's steepest-descent driver and SLSQP with the roll requirement as a constraint."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
import pytest

from omase.om import SteepestDescentDriver, problem_from_case
from omase_test_support import CASES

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
