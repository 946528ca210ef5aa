"""AFW-like wing: the paper's model layout and behaviour (issue: open loop near 2 psi, start law below q_d)."""

from __future__ import annotations

import numpy as np
import pytest

from omase.analysis import model_of
from omase.case import load_case
from omase.rfa import load_or_fit
from omase.stability.flutter import flutter
from omase_test_support import ROOT, load_script

CASE = ROOT / "cases" / "afw_like" / "afw_like.yaml"
gen = load_script(ROOT / "cases" / "afw_like" / "generate.py", "afw_like_generate")


@pytest.fixture(scope="module")
def case():
    return load_case(CASE)


def test_layout_matches_the_paper(case):
    m = model_of(case)
    assert m.pencil().N == 28  # 12 structural + 4 aerodynamic + 12 actuator states
    assert case.n == 6 and case.Ks[0, 0] == 0.0 and np.all(np.diag(case.Ks)[1:] > 0)  # roll + 5 elastic
    assert case.surfaces == ["LE_in", "TE_in", "LE_out", "TE_out"] and len(case.actuators) == 4
    assert [s.kind for s in case.sensors] == ["rate"] and case.units == "in-lb-s"


def test_open_loop_flutter_near_two_psi_and_start_law_below_q_design(case):
    m = model_of(case)
    open_loop = flutter(m, case.q_max, G=np.zeros((4, 1)))
    assert 1.5 < open_loop.q_f < 2.5  # the paper's AFW: 1.943 psi
    start = flutter(m, case.q_max)  # surface 2 alone, G2 = -0.124
    assert start.q_f < case.q_design  # the paper's start law: 1.382 psi < q_d = 1.5 psi


def test_table1_and_roll_requirement(case):
    rows = gen.table1(case, load_or_fit(case))
    eff = {name: e for name, _, e, _ in rows}
    # Like the AFW: trailing-edge surfaces lose effectiveness, leading-edge ones gain (wing twist).
    assert 0 < eff["TE_in"] < 1 and 0 < eff["TE_out"] < 1 and eff["LE_in"] > 1 and eff["LE_out"] > 1
    L2 = rows[1][3]
    L_req = gen.G2_START * L2
    assert case.G[1, 0] * L2 == pytest.approx(L_req)  # the start law meets Eq. 40 with surface 2 alone
