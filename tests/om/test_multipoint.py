"""The README's multipoint route: one ASEDesignGroup per flight point in an om.ParallelGroup (serial
here, one point per rank under MPI), each point's q_f that of its own case."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
import pytest

from omase.analysis import model_of
from omase.case import load_case
from omase.om import ASEDesignGroup
from omase.om.group import DesignSpec
from omase.stability.flutter import flutter
from omase_test_support import CASES


def test_parallel_group_of_design_points():
    prob = om.Problem(reports=None)
    points = prob.model.add_subsystem("points", om.ParallelGroup())
    models = {}
    for name in ("ase", "ase2"):
        case = load_case(CASES / f"{name}.yaml")
        models[name] = m = model_of(case)
        points.add_subsystem(name, ASEDesignGroup(model=m, spec=DesignSpec(), q_max=float(case.q_max)))
    prob.setup()
    for name, m in models.items():
        for k in ("Ms_gen", "Ks_gen", "Mc_gen"):
            prob.set_val(f"points.{name}.{k}", getattr(m, k[:2] if k != "Mc_gen" else "Mc"))
    prob.run_model()
    for name, m in models.items():
        q_max = float(load_case(CASES / f"{name}.yaml").q_max)
        assert prob.get_val(f"points.{name}.q_f")[0] == pytest.approx(flutter(m, q_max).q_f, rel=1e-12)
    assert np.isfinite(prob.get_val("points.ase.gm_pos_db")).all()
