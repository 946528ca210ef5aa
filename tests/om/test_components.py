"""check_partials of every omase component.

Assembly components (no eig) are checked by OpenMDAO's plain ``check_partials()``: their declared defaults are
complex step, exact to round-off, which forward FD (OpenMDAO's own default) could not meet at 1e-10. Eigen-based
components are checked entry by entry against central differences of the whole component with a step-size
study (``fd_check``): every nonzero pencil entry, every entry of B, Cv, Ca, G and q_design, and a sample of the
structurally zero entries of E0 and F0.
"""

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
    MarginDampingKSComp,
    MarginsComp,
    ObjectiveComp,
    RollMomentComp,
    StateSpaceComp,
    StructuralModificationComp,
)
from omase.om.statespace import PencilInterface, pencil_values
from omase.statespace import model_inputs
from omase.structure.modification import ModalBasis
from omase_test_support import fd_check

PENCIL = ("E0", "F0", "B", "Cv", "Ca")
WRT = [*PENCIL, "G", "q_design"]
# Entry-by-entry FD tolerance: the worst entry seen is 0.9 of it (q_f, omega_f and FM with respect to E0, F0
# and G; the margins, KS damping and KS margins 0.5 or less): a relative 1e-5 plus what FD cannot resolve.
RTOL = 1e-5


def _prob(comp, values=None):
    p = om.Problem(reports=None)
    p.model.add_subsystem("c", comp, promotes=["*"])
    p.setup(force_alloc_complex=True)
    for k, v in (values or {}).items():
        p.set_val(k, v)
    p.run_model()
    return p


def _pencil_values(model, G=None, q_design=40000.0):
    return pencil_values(model) | {"G": model.G if G is None else G, "q_design": q_design}


def _present(p, names):
    """The variables of ``names`` the problem has (a pencil array no input reaches does not travel)."""
    out = []
    for w in names:
        try:
            p.get_val(w)
        except (KeyError, RuntimeError):
            continue
        out.append(w)
    return out


def _assert_fd(p, of, wrt=WRT, rtol=RTOL, **kw):
    worst, report = fd_check(p, of, _present(p, wrt), rtol=rtol, **kw)
    assert worst <= 1.0, report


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
    assert_check_partials(p.check_partials(out_stream=None), atol=1e-10, rtol=1e-10)
    g = _prob(
        GeneralizedStructureComp(n=2, nc=1), {"Ms_gen": ase_model.Ms, "Ks_gen": ase_model.Ks, "Mc_gen": ase_model.Mc}
    )
    assert_check_partials(g.check_partials(out_stream=None), atol=1e-12, rtol=1e-12)


def test_structural_modification_with_modal_damping_plain_check_partials():
    """Bs follows the structure (the basis's zeta): its analytic partials against a plain check_partials (central
    differences, declared: complex step is wrong through Cholesky and eigh), and its value against the modes of
    (Ks, Ms) computed here: X^T Bs X = diag(2 zeta omega), the rigid-body mode undamped."""
    import scipy.linalg as sla

    rng = np.random.default_rng(3)
    n, nv = 4, 2
    B = rng.normal(size=(n, n))
    Ms0 = B @ B.T + n * np.eye(n)
    C = rng.normal(size=(n - 1, n - 1))
    Ks0 = np.zeros((n, n))
    Ks0[1:, 1:] = C @ C.T + np.eye(n - 1)  # coordinate 0 rigid
    dMs = np.array([(lambda a: 0.1 * (a + a.T))(rng.normal(size=(n, n))) for _ in range(nv)])
    dKs = np.zeros((nv, n, n))
    for i in range(nv):
        D = rng.normal(size=(n - 1, n - 1))
        dKs[i, 1:, 1:] = 0.3 * (D + D.T)
    basis = ModalBasis(["a", "b"], Ks0, Ms0, np.zeros((n, 0)), dKs, dMs, np.zeros((nv, n, 0)), zeta=0.02)
    p = _prob(StructuralModificationComp(basis=basis), {"p_struct": [0.4, -0.3]})
    Ms, Ks, Bs = (p.get_val(k) for k in ("Ms", "Ks", "Bs"))
    w2, X = sla.eigh(Ks, Ms)
    assert np.allclose(X.T @ Bs @ X, np.diag(2 * 0.02 * np.sqrt(np.maximum(w2, 0))), atol=1e-12)
    data = p.check_partials(out_stream=None)
    # Central differences of step 1e-6 on entries of size ~1: truncation ~1e-12, round-off ~1e-10 relative.
    assert_check_partials(data, atol=1e-8, rtol=1e-7)


def test_statespace_plain_check_partials_is_complex_step(ase_model_two_sensors):
    from omase.case import Sensor

    m = ase_model_two_sensors
    m = m.with_(sensors=[m.sensors[0], Sensor("plunge_acc", "acceleration", np.array([1.0, 0.3]))])
    p = _prob(StateSpaceComp(model=m), model_inputs(m))
    P = m.pencil()
    for k, v in pencil_values(m, P).items():  # the pencil's own entries at the pattern
        assert np.array_equal(p.get_val(k), v)
    # Only the pattern travels, and outside it the assembly at other inputs equals the model's (constant) entries.
    other = m.with_(Ms=2.0 * m.Ms, Ks=3.0 * m.Ks)
    Po, iface = other.pencil(), PencilInterface(m)
    back = iface.pencil(pencil_values(m, Po))
    for k in PENCIL:
        assert np.array_equal(getattr(back, k), getattr(Po, k))
        assert iface.pattern[k].size < getattr(P, k).size or getattr(P, k).size == 0
    # Forward FD (OpenMDAO's default) leaves ~1e-3 here (the stiffness entries are ~1e7); complex step 1e-13.
    assert_check_partials(p.check_partials(out_stream=None), atol=1e-9, rtol=1e-10)


def test_control_components_plain_check_partials(ase_model):
    A0, q = ase_model.rfa.A0, 40000.0
    r = np.array([-1.0, 0.0])
    eff = _prob(
        ControlEffectivenessComp(A0=A0, r=r, rigid=[], surface_of=[0, 0], q_units="Pa"),
        {"Ks": ase_model.Ks, "q_design": q},
    )
    assert_check_partials(eff.check_partials(out_stream=None), atol=1e-8, rtol=1e-10)
    # A structure a million times stiffer is rigid: L_delta -> -q r . Ac0 (the moment of the surface alone).
    stiff = _prob(
        ControlEffectivenessComp(A0=A0, r=r, rigid=[], surface_of=[0], q_units="Pa"),
        {"Ks": 1e6 * ase_model.Ks, "q_design": q},
    )
    rigid = -q * r @ A0[:, ase_model.n :]
    assert stiff.get_val("L_delta")[0] == pytest.approx(rigid[0], rel=1e-4)  # elastic part ~ q As0/Ks ~ 1e-5
    L = np.array([5681.0, 24261.0, 8921.0])
    dep = _prob(
        DependentGainComp(shape=(3, 1), dependent=1, sensor=0, L_req=-3000.0),
        {"G": [[0.01], [0.0], [0.05]], "L_delta": L},
    )
    G = dep.get_val("G_closed")
    assert G[1, 0] == pytest.approx((-3000.0 - 0.01 * L[0] - 0.05 * L[2]) / L[1], rel=1e-14)  # Eq. 40 solved
    assert (G[0, 0], G[2, 0]) == (0.01, 0.05)  # the free gains pass through
    assert_check_partials(dep.check_partials(out_stream=None), atol=1e-12, rtol=1e-12)
    roll = _prob(RollMomentComp(shape=(3, 1)), {"G": G, "L_delta": L})
    assert roll.get_val("roll_moment")[0] == pytest.approx(-3000.0, rel=1e-14)
    assert_check_partials(roll.check_partials(out_stream=None), atol=1e-12, rtol=1e-12)


@pytest.mark.parametrize("ks_rho", [None, 2.0])
def test_objective_is_eq42_and_checks_by_complex_step(ks_rho):
    p = _prob(ObjectiveComp(n_loops=2, ks_rho=ks_rho), {"FM": 0.3, "gm_pos_db": [3.5, 2.9]})
    J = p.get_val("J")[0]
    if ks_rho is None:
        assert J == pytest.approx(0.1 / 0.3 + 1 / 2.9, rel=1e-15)  # Eq. 42
    else:  # KS lies between the minimum and the minimum - ln(n)/rho
        assert 0.1 / 0.3 + 1 / 2.9 < J < 0.1 / 0.3 + 1 / (2.9 - np.log(2) / ks_rho)
    assert_check_partials(p.check_partials(out_stream=None), atol=1e-12, rtol=1e-12)


def test_fm_bound_gap_is_each_margin_above_the_bound_and_checks_plainly():
    from omase.om.objective import FMBoundComp

    p = _prob(FMBoundComp(), {"FM_f": 0.7, "FM_div": 0.35, "FM_b": 0.3})
    assert p.get_val("FM_gap") == pytest.approx([0.4, 0.05], abs=1e-15)
    assert_check_partials(p.check_partials(out_stream=None), atol=1e-12, rtol=1e-12)


def test_objective_is_continuous_and_decreasing_through_instability():
    """J never rewards instability and never freezes: it falls as each margin grows, also below zero, with a
    gradient that is never zero; it is Eq. 42 above the knees and continuous at them."""
    from omase.objective import FM_KNEE, GM_KNEE, objective

    fm = np.linspace(-1.0, 1.0, 401)
    J = np.array([objective(f, np.array([3.0]))[0] for f in fm])
    dJ = np.array([objective(f, np.array([3.0]))[1] for f in fm])
    assert np.all(np.diff(J) < 0) and np.all(dJ < 0)
    gm = np.linspace(-10.0, 10.0, 401)
    Jg = np.array([objective(0.3, np.array([g]))[0] for g in gm])
    dJg = np.array([objective(0.3, np.array([g]))[2][0] for g in gm])
    assert np.all(np.diff(Jg) < 0) and np.all(dJg < 0)
    for knee, f in ((FM_KNEE, lambda m: objective(m, np.array([3.0]))[0]), (GM_KNEE, lambda m: objective(0.3, [m])[0])):
        assert f(knee - 1e-12) == pytest.approx(f(knee + 1e-12), rel=1e-10)
    # Above the knees: the paper's J; an unstable design is worse than any stable one near it.
    assert objective(0.3, np.array([3.0]))[0] == pytest.approx(0.1 / 0.3 + 1 / 3.0, rel=1e-15)
    assert objective(-0.2, np.array([3.0]))[0] > objective(0.01, np.array([3.0]))[0]
    # The slopes are the analytic ones (central FD of J).
    for f0, g0 in ((-0.2, 3.0), (0.3, -1.0), (0.02, 0.2)):
        _, dfm, dgm = objective(f0, np.array([g0]))
        h = 1e-6
        assert dfm == pytest.approx((objective(f0 + h, [g0])[0] - objective(f0 - h, [g0])[0]) / (2 * h), rel=1e-7)
        assert dgm[0] == pytest.approx((objective(f0, [g0 + h])[0] - objective(f0, [g0 - h])[0]) / (2 * h), rel=1e-7)


def test_flutter_comp_entry_by_entry(ase_model, ase_exact):
    from omase.stability.frequency_domain import exact_flutter

    p = _prob(FlutterComp(model=ase_model, q_max=3e5, q_units="Pa"), _pencil_values(ase_model))
    # The exact frequency-domain q_f of the same section (Theodorsen): the automatic fit holds it to half the
    # verification tolerance (0.5 %); seen: +0.04 %.
    assert p.get_val("q_f")[0] == pytest.approx(exact_flutter(ase_exact, 3e5).q_f, rel=5e-3)
    _assert_fd(p, ["q_f", "omega_f", "FM"])


def test_flutter_margin_of_a_design_unstable_from_the_start(ase_model):
    """A loop unstable without airflow: FM = -1 - sigma of the most unstable root at the smallest q, a number
    below -1 with the FD slope of the whole solver, not a floor."""
    from omase.stability.eigen import eig_lr

    G = np.array([[0.5]])  # the pitch-rate loop unstable in still air (a real root)
    P = ase_model.pencil()
    lam = eig_lr(*P.closed(1e-6 * 3e5, G))[0]
    assert lam.real.max() > 0  # reference: the closed-loop roots themselves
    p = _prob(FlutterComp(model=ase_model, q_max=3e5, q_units="Pa"), _pencil_values(ase_model, G=G))
    assert p.get_val("q_f")[0] == 0.0 and p.get_val("FM")[0] < -1.0
    _assert_fd(p, ["FM"], wrt=["F0", "Cv", "G", "q_design"])


def test_margins_comp_entry_by_entry_with_all_four_margins(ase_model, ase_exact):
    """At 60 kPa the pitch-rate loop has GM+, GM-, PM+ and PM-: each against the exact broken-loop margin, and
    each derivative entry against FD."""
    from omase.stability.frequency_domain import exact_margins

    p = _prob(MarginsComp(model=ase_model, loops=[[0, 0]], q_units="Pa"), _pencil_values(ase_model, q_design=6e4))
    ex = exact_margins(ase_exact, 6e4, 0, 0)
    # Against the exact margins: seen 0.027 dB (GM-) and 0.016 deg (PM-); limits about three times that.
    for out, key, tol in (("gm_pos_db", "gm_pos", 0.1), ("gm_neg_db", "gm_neg", 0.1)):
        assert p.get_val(out)[0] == pytest.approx(ex[key][0], abs=tol)
    for out, key in (("pm_pos_deg", "pm_pos"), ("pm_neg_deg", "pm_neg")):
        assert p.get_val(out)[0] == pytest.approx(ex[key][0], abs=0.05)
    _assert_fd(p, ["gm_pos_db", "gm_neg_db", "pm_pos_deg", "pm_neg_deg"])


def test_margins_of_an_unstable_loop_are_the_restoring_changes(ase_model, ase_exact):
    """Beyond flutter (70 kPa) the nominal loop is unstable; raising the gain restores it: GM- is that (positive)
    change, equal to the exact first crossing above the nominal gain, with FD derivatives. GM+ (lowering the gain
    does not restore) is saturated at the far end, -40 dB, with zero partials."""
    from omase.stability.frequency_domain import exact_margins

    p = _prob(MarginsComp(model=ase_model, loops=[[0, 0]], q_units="Pa"), _pencil_values(ase_model, q_design=7e4))
    gm_neg = p.get_val("gm_neg_db")[0]
    assert gm_neg > 0
    assert gm_neg == pytest.approx(exact_margins(ase_exact, 7e4, 0, 0)["gm_pos"][0], abs=0.02)  # seen 0.006 dB
    assert p.get_val("gm_pos_db")[0] == -40.0
    _assert_fd(p, ["gm_neg_db"], wrt=["F0", "Cv", "G", "q_design"])


def test_margins_comp_cross_gains(ase_model_two_sensors):
    """Two loops closed: each margin's derivatives with respect to the other loop's gain."""
    m = ase_model_two_sensors
    p = _prob(MarginsComp(model=m, loops=[[0, 0], [0, 1]], q_units="Pa"), _pencil_values(m))
    _assert_fd(p, ["gm_pos_db", "pm_pos_deg", "pm_neg_deg"], wrt=["G", "q_design"])


def test_damping_ks_comp_entry_by_entry(generator):
    """At a non-nominal point of the split-flap section (both gains closed)."""
    from omase_test_support import model_of_case

    m = model_of_case(generator.ase2())
    p = _prob(DampingKSComp(model=m, fm_req=0.44, q_units="Pa"), _pencil_values(m, G=np.array([[0.05], [0.02]])))
    _assert_fd(p, ["ks_damping"])
    # The plain check_partials() with the declared defaults passes at its own 1e-5 (the Cv floor is the KS one).
    data = p.check_partials(out_stream=None)
    worst = max(
        np.abs(np.asarray(d["J_fwd"]) - np.asarray(d["J_fd"])).max() / max(np.abs(np.asarray(d["J_fd"])).max(), 1e-30)
        for d in data["c"].values()
    )
    assert worst < 1e-5


@pytest.mark.parametrize("q_design", [2e4, 7e4])
def test_margin_damping_ks_comp(ase_model, q_design):
    """Negative where every perturbed loop is stable (20 kPa: GM+ 6.1 dB > 6 dB), positive where one is not
    (70 kPa: beyond flutter); entry by entry against FD on both sides."""
    from omase.stability.margins import margins

    p = _prob(
        MarginDampingKSComp(model=ase_model, loops=[[0, 0]], q_units="Pa"), _pencil_values(ase_model, q_design=q_design)
    )
    mr = margins(ase_model, q_design)
    gm = mr.loops[0].gm_pos.value
    ks = p.get_val("ks_margins")[0]
    assert (ks < 0) == (mr.stable and gm is not None and gm > 6.0 and mr.loops[0].pm_pos.value > 45.0)
    _assert_fd(p, ["ks_margins"])
