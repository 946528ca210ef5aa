"""check_partials of every omase component: complex step for the assembly, central FD through eig."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
import pytest
from openmdao.utils.assert_utils import assert_check_partials

from omase.om import (
    ControlEffectivenessComp,
    DampingKSComp,
    DependentGainComp,
    FlutterComp,
    GeneralizedStructureComp,
    MarginsComp,
    ObjectiveComp,
    RollMomentComp,
    StateSpaceComp,
    StructuralModificationComp,
)
from omase.statespace import model_inputs
from omase.structure.modification import ModalBasis


def _prob(comp, values=None):
    p = om.Problem(reports=None)
    p.model.add_subsystem("c", comp, promotes=["*"])
    p.setup(force_alloc_complex=True)
    for k, v in (values or {}).items():
        p.set_val(k, v)
    p.run_model()
    return p


def _pencil_values(model):
    P = model.pencil()
    return {k: getattr(P, k) for k in ("E0", "F0", "B", "Cv", "Ca")}


def test_structural_modification_complex_step(ase_model):
    rng = np.random.default_rng(0)
    ndof, n, nc = 5, 2, 1
    Psi, Psi_c = rng.normal(size=(ndof, n)), rng.normal(size=(ndof, nc))
    sym = [(lambda a: a + a.T)(rng.normal(size=(ndof, ndof))) for _ in range(5)]
    basis = ModalBasis.from_fe(
        Psi, sym[0], sym[1], [sym[2], sym[3]], [sym[4], 0 * sym[4]], ["t1", "t2"], Psi_c, mass0=2.0, dmass=[0.5, 0.0]
    )
    p = _prob(StructuralModificationComp(basis=basis), {"p_struct": [1.3, 0.7]})
    assert p.get_val("mass_struct")[0] == pytest.approx(2.0 + 1.3 * 0.5, rel=1e-15)
    # Eq. 25-26: Ks = Psi^T (K0 + sum p_i K_i/p_i) Psi.
    assert np.allclose(p.get_val("Ks"), Psi.T @ (sym[0] + 1.3 * sym[2] + 0.7 * sym[3]) @ Psi)
    assert np.allclose(p.get_val("Mc"), Psi.T @ (sym[1] + 1.3 * sym[4]) @ Psi_c)
    assert_check_partials(p.check_partials(method="cs", out_stream=None), atol=1e-9, rtol=1e-9)
    g = _prob(
        GeneralizedStructureComp(n=2, nc=1), {"Ms_gen": ase_model.Ms, "Ks_gen": ase_model.Ks, "Mc_gen": ase_model.Mc}
    )
    assert_check_partials(g.check_partials(method="cs", out_stream=None), atol=1e-9, rtol=1e-9)


def test_statespace_complex_step(ase_model_two_sensors):
    from omase.case import Sensor

    m = ase_model_two_sensors
    m = m.with_(sensors=[m.sensors[0], Sensor("plunge_acc", "acceleration", np.array([1.0, 0.3]))])
    p = _prob(StateSpaceComp(model=m), model_inputs(m))
    P = m.pencil()
    for k in ("E0", "F0", "B", "Cv", "Ca"):
        assert np.array_equal(p.get_val(k), getattr(P, k))
    data = p.check_partials(method="cs", out_stream=None)
    assert_check_partials(data, atol=1e-8, rtol=1e-10)


def test_control_components_complex_step(ase_model):
    n = 2
    A0 = ase_model.rfa.A0
    eff = _prob(
        ControlEffectivenessComp(A0=A0, r=np.array([-1.0, 0.0]), rigid=[], surface_of=[0, 0], q_units="Pa"),
        {"Ks": ase_model.Ks, "q_design": 40000.0},
    )
    assert_check_partials(eff.check_partials(method="cs", out_stream=None), atol=1e-6, rtol=1e-9)
    assert eff.get_val("L_delta").shape == (2,)
    dep = _prob(
        DependentGainComp(shape=(3, 1), dependent=1, sensor=0, L_req=-3000.0),
        {"G": [[0.01], [0.0], [0.05]], "L_delta": [5681.0, 24261.0, 8921.0]},
    )
    G = dep.get_val("G_closed")
    assert G[:, 0] @ [5681.0, 24261.0, 8921.0] == pytest.approx(-3000.0)  # Eq. 40 holds
    assert_check_partials(dep.check_partials(method="cs", out_stream=None), atol=1e-10, rtol=1e-10)
    roll = _prob(RollMomentComp(shape=(3, 1)), {"G": G, "L_delta": [5681.0, 24261.0, 8921.0]})
    assert roll.get_val("roll_moment") == pytest.approx(-3000.0)
    assert_check_partials(roll.check_partials(method="cs", out_stream=None), atol=1e-10, rtol=1e-10)
    assert n == 2


@pytest.mark.parametrize("ks_rho", [None, 2.0])
def test_objective_complex_step(ks_rho):
    p = _prob(ObjectiveComp(n_loops=2, ks_rho=ks_rho), {"FM": 0.3, "gm_pos_db": [3.5, 2.9]})
    J = p.get_val("J")[0]
    if ks_rho is None:
        assert J == pytest.approx(0.1 / 0.3 + 1 / 2.9)  # Eq. 42
    else:
        assert J >= 0.1 / 0.3 + 1 / 2.9  # the KS bound is below the minimum margin
    assert_check_partials(p.check_partials(method="cs", out_stream=None), atol=1e-10, rtol=1e-10)


def _fd_check(p, comp_name, rtol):
    """Central FD with a step relative to each input's size (eig-based: no complex step)."""
    data = p.check_partials(out_stream=None)  # the components' own defaults: central FD, per-input steps
    worst = 0.0
    for (of, wrt), d in data[comp_name].items():
        J, fd = np.asarray(d["J_fwd"]), np.asarray(d["J_fd"])
        scale = np.abs(fd).max()
        if scale == 0:
            assert np.abs(J).max() == 0, (of, wrt)
            continue
        worst = max(worst, np.abs(J - fd).max() / scale)
    assert worst < rtol, worst


def test_flutter_comp_partials_central_fd(ase_model, ase_exact):
    from omase.stability.frequency_domain import exact_flutter

    vals = {**_pencil_values(ase_model), "G": ase_model.G, "q_design": 40000.0}
    p = _prob(FlutterComp(model=ase_model, q_max=3e5, q_units="Pa"), vals)
    # The exact frequency-domain q_f of the same section (Theodorsen): the automatic fit holds it to half the
    # verification tolerance (0.5 %); seen: +0.04 %.
    assert p.get_val("q_f")[0] == pytest.approx(exact_flutter(ase_exact, 3e5).q_f, rel=5e-3)
    _fd_check(p, "c", 1e-5)


def test_margins_comp_partials_central_fd(ase_model_two_sensors):
    m = ase_model_two_sensors
    vals = {**_pencil_values(m), "G": m.G, "q_design": 40000.0}
    p = _prob(MarginsComp(model=m, loops=[[0, 0], [0, 1]], q_units="Pa"), vals)
    assert p.get_val("gm_pos_db").shape == (2,)
    _fd_check(p, "c", 1e-5)


def test_objective_never_rewards_an_unstable_design():
    """Eq. 42 is defined for FM > 0 and GM_m > 0: a negative FM must not give a small or negative J."""
    from omase.objective import objective

    J_ok = objective(0.3, np.array([3.0]))[0]
    J_bad, dfm, _ = objective(-0.2, np.array([3.0]))
    assert J_bad > 10 * J_ok and dfm == 0.0
    assert objective(0.3, np.array([0.0]))[0] > 100


def test_damping_ks_comp_partials_central_fd(ase_model):
    vals = {**_pencil_values(ase_model), "G": ase_model.G, "q_design": 40000.0}
    p = _prob(DampingKSComp(model=ase_model, fm_req=0.44, q_units="Pa"), vals)
    assert p.get_val("ks_damping")[0] > -1.0
    _fd_check(p, "c", 1e-5)
