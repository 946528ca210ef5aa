"""A plain ``check_partials(compact_print=True)`` on the README problem, exactly as a user runs it, passes
OpenMDAO's default tolerance (1e-6) for every component: complex step for the assembly components, directional
central differences for the eigen-based ones (their declared check options, omase.om.checks)."""

from __future__ import annotations

import io

import numpy as np
import pytest
from openmdao.utils.assert_utils import assert_check_partials

from omase.om import problem_from_case
from omase_test_support import CASES

# The README's design problem (section "OpenMDAO").
SPEC = dict(
    gains=[("flap_in", "pitch_rate"), ("flap_out", "pitch_rate")],
    dependent="flap_in",
    roll={"r": [-1.0, 0.0]},
    struct={"k_pitch": {"Ks": [[1, 1]]}},
    struct_bounds=(0.9, 1.1),
    loops=[(0, 0), (1, 0)],
)


@pytest.mark.parametrize("seed", [0, 7])  # OpenMDAO draws the directions from numpy's global generator
def test_plain_check_partials_on_the_readme_problem(seed):
    prob = problem_from_case(CASES / "ase2.yaml", **SPEC)
    prob.run_model()
    np.random.seed(seed)
    data = prob.check_partials(compact_print=True, out_stream=io.StringIO())
    assert {c.split(".")[-1] for c in data} >= {"flutter", "margins", "statespace", "structure", "objective"}
    assert_check_partials(data)  # OpenMDAO's defaults: atol = rtol = 1e-6
