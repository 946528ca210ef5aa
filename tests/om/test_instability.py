"""Every instability counts (Eq. 10): the design group's flutter margin, KS damping and clearance see the
zero-frequency roll instability of the AFW-like wing, with analytic derivatives checked against finite differences
of the whole solver and values against the exact frequency-domain solution of the tabulated Q(ik)."""

from __future__ import annotations

import numpy as np
import pytest

from omase.analysis import clearance, model_of
from omase.case import load_case
from omase.om import problem_from_case
from omase.stability.flutter import flutter
from omase.stability.frequency_domain import FDSystem, exact_flutter
from omase_test_support import ROOT, load_script

AFW = ROOT / "cases" / "afw_like" / "afw_like.yaml"
# A trailing-edge-only roll law (G1 = G3 = 0): the roll-subsidence root goes unstable at ~2.03 psi, above both
# trailing-edge reversals (1.80, 1.88 psi) and below q_d (1 + 0.44) = 2.16 psi; the flutter point is at 2.45 psi.
G_TE = np.array([[0.0], [-0.0624076], [0.0], [-0.0321134]])


@pytest.fixture(scope="module")
def afw():
    case = load_case(AFW)
    exact = exact_flutter(FDSystem.from_case(case).with_gains(G_TE), case.q_max)
    return case, exact


def test_flutter_margin_counts_the_zero_frequency_instability(afw):
    case, exact = afw
    assert exact.kind == "divergence" and exact.q_inst < exact.q_f  # the reference: the tabulated Q(ik)
    p = problem_from_case(case, ks_damping={})
    p.set_val("G", G_TE)
    p.run_model()
    # The fit's state space against the exact solution: 6e-6 relative seen; 1e-4 is the fit's own level.
    assert p.get_val("q_div")[0] == pytest.approx(exact.divergence_q, rel=1e-4)
    assert p.get_val("q_inst")[0] == pytest.approx(exact.q_inst, rel=1e-4)
    assert p.get_val("q_f")[0] == pytest.approx(exact.q_f, rel=1e-3)  # the flutter point stays an output
    assert p.get_val("FM")[0] == pytest.approx(exact.q_inst / case.q_design - 1.0, rel=1e-3)
    # Each mechanism's own margin (fm_bound's constraints): the q it stands for against its exact crossing, to
    # the tolerances of q_div and q_f above.
    assert (1.0 + p.get_val("FM_div")[0]) * case.q_design == pytest.approx(exact.divergence_q, rel=1e-4)
    assert (1.0 + p.get_val("FM_f")[0]) * case.q_design == pytest.approx(exact.q_f, rel=1e-3)
    assert p.get_val("FM")[0] < 0.44  # what omase analyse says of this law
    assert p.get_val("ks_damping")[0] > 0  # the KS damping sees the real root in the right half-plane too
    cl = clearance(case, model_of(case), case.q_max, case.q_design, G=G_TE)
    assert not cl.cleared and cl.kind_exact == "divergence"
    assert any(r.startswith("divergence at q =") for r in cl.reasons)


def test_divergence_partials_match_finite_differences_of_the_solver(afw):
    """dq_div/dG (Eq. 18 at a real root) against central differences of the whole q sweep and crossing search."""
    case, _ = afw
    p = problem_from_case(case, ks_damping={})
    p.set_val("G", G_TE)
    p.run_model()
    J = p.compute_totals(of=["q_div", "FM", "q_inst", "FM_div", "FM_f"], wrt=["G"], return_format="dict")
    m = model_of(case)
    h = 1e-6  # q_div is refined to 1e-10 relative: FD truncation and noise both near 1e-9 here
    for i in range(4):
        qs, qf = [], []
        for sgn in (1, -1):
            G = G_TE.copy()
            G[i, 0] += sgn * h
            res = flutter(m, case.q_max, G=G)
            qs.append(res.divergence_q)
            qf.append(res.q_f)
        fd = (qs[0] - qs[1]) / (2 * h)
        # 1e-9 relative seen between the analytic and FD slopes; 1e-6 allows for FD noise on other entries.
        assert J["q_div"]["G"][0, i] == pytest.approx(fd, rel=1e-6, abs=1e-9)
        assert J["q_inst"]["G"][0, i] == pytest.approx(fd, rel=1e-6, abs=1e-9)
        assert J["FM"]["G"][0, i] == pytest.approx(fd / case.q_design, rel=1e-6, abs=1e-9)
        assert J["FM_div"]["G"][0, i] == pytest.approx(fd / case.q_design, rel=1e-6, abs=1e-9)
        fd_f = (qf[0] - qf[1]) / (2 * h) / case.q_design
        assert J["FM_f"]["G"][0, i] == pytest.approx(fd_f, rel=1e-6, abs=1e-9)  # the flutter crossing's Eq. 18


def test_ks_damping_gradient_through_a_real_root(afw):
    """d ks_damping / dG with the real roll root carrying the weight, against central differences."""
    case, _ = afw
    p = problem_from_case(case, ks_damping={})
    p.set_val("G", G_TE)
    p.run_model()
    J = p.compute_totals(of=["ks_damping"], wrt=["G"], return_format="dict")["ks_damping"]["G"]
    h = 1e-7
    for i in (1, 3):
        vals = []
        for sgn in (1, -1):
            G = G_TE.copy()
            G[i, 0] += sgn * h
            p.set_val("G", G)
            p.run_model()
            vals.append(p.get_val("ks_damping")[0])
        assert J[0, i] == pytest.approx((vals[0] - vals[1]) / (2 * h), rel=1e-5)  # 1e-7 seen


def test_flutter_cache_follows_q_design(afw):
    """q_design is part of FlutterComp's cache key: a new q_d gives its own FM, q_d = 0 is refused by name."""
    import openmdao.api as om

    case, exact = afw
    p = problem_from_case(case)
    p.set_val("G", G_TE)
    p.run_model()
    fm = p.get_val("FM")[0]
    p.set_val("q_design", 1.0)
    p.run_model()
    assert p.get_val("FM")[0] == pytest.approx((1.0 + fm) * case.q_design / 1.0 - 1.0, rel=1e-12)
    p.set_val("q_design", 0.0)
    with pytest.raises(om.AnalysisError, match="q_design"):
        p.run_model()


def test_fm_bound_converges_where_flutter_and_divergence_meet(afw):
    """The roll-rate loops of the filter study (notch and roll-off held, G2 from the roll requirement): its
    minimum of J lies where the flutter crossing meets the roll instability, a kink of FM = min(FM_f, FM_div)
    on which SLSQP ran into its iteration limit (KKT 4e-2). With ``fm_bound`` it stops first-order optimal at
    the meeting point, and that point is the minimum of the paper's J along the roll-constrained line through
    it (the whole solver at G4 +- h, G2 solved from the requirement)."""
    import openmdao.api as om

    from omase.om.optimality import driver_optimality

    case, _ = afw
    gen = load_script(ROOT / "cases" / "afw_like" / "generate.py", "afw_like_generate")
    sf = load_script(ROOT / "cases" / "afw_like" / "study_filter.py", "afw_like_study_filter")
    held = sf.filtered(case)
    spec = gen.te_loops_spec(case) | dict(ks_rho=10.0)
    drv = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=30, tol=1e-9, disp=False)
    p = problem_from_case(held, driver=drv, fm_bound=True, **spec)
    p.set_val("G", G_TE)
    p.set_val("FM_b", p.get_val("FM"))  # problem_from_case started it at the case's own gains
    p.run_driver()
    opt = driver_optimality(p, drv._scipy_optimize_result.message)
    assert opt.converged, opt.message
    fm_f, fm_div = p.get_val("FM_f")[0], p.get_val("FM_div")[0]
    assert fm_f == pytest.approx(fm_div, abs=1e-7)  # both active: the meeting point (4e-14 seen)
    G = p.get_val("G_closed").copy()
    J_star = 0.1 / min(fm_f, fm_div)
    line = problem_from_case(held, **(spec | dict(roll_constraint=False, L_req=p.omase_spec.L_req)))
    J = {}
    for d in (-1e-4, 0.0, 1e-4):
        g = G.copy()
        g[3, 0] += d
        line.set_val("G", g)
        line.run_model()
        assert line.get_val("roll_moment")[0] == pytest.approx(p.omase_spec.L_req, rel=1e-12)
        J[d] = line.get_val("J")[0]
    assert J[0.0] == pytest.approx(p.get_val("J")[0], rel=1e-9)  # J of FM_b is J of FM at the optimum
    assert J[0.0] >= J_star  # the GM term is positive
    assert J[-1e-4] > J[0.0] and J[1e-4] > J[0.0]
