"""The README's multipoint route: one ASEDesignGroup per flight point in an om.ParallelGroup (serial
here, one point per rank under MPI), each point's q_f that of its own case."""

from __future__ import annotations

import openmdao.api as om
import pytest

from omase.analysis import model_of
from omase.case import load_case
from omase.om import ASEDesignGroup
from omase.om.group import DesignSpec
from omase.stability.flutter import flutter
from omase.stability.margins import margins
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
        prob.set_val(f"points.{name}.q_design", load_case(CASES / f"{name}.yaml").q_design)
    prob.run_model()
    for name, m in models.items():
        q_max = float(load_case(CASES / f"{name}.yaml").q_max)
        assert prob.get_val(f"points.{name}.q_f")[0] == pytest.approx(flutter(m, q_max).q_f, rel=1e-12)
    # Each point's margins are those of its own case at its own q_d (the core's, one path).
    q_d = load_case(CASES / "ase.yaml").q_design
    assert prob.get_val("points.ase.gm_pos_db")[0] == pytest.approx(
        margins(models["ase"], q_d).loops[0].gm_pos.value, rel=1e-12
    )
