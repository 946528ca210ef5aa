"""AFW-like wing: the paper's model layout and behaviour (issue: open loop near 2 psi, start law below q_d)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
import pytest

from omase.analysis import model_of
from omase.case import load_case
from omase.fits import load_or_fit
from omase.stability.flutter import flutter
from omase_test_support import ROOT, load_script

CASE = ROOT / "cases" / "afw_like" / "afw_like.yaml"
# Two BLAS kernels on this machine (OpenBLAS Haswell and, with OPENBLAS_CORETYPE=Sandybridge, one without FMA)
# gave `omase design --quick` numbers that differ by at most 2.7e-6 relative (a gauge of the structure + control
# design w = 1 after its iterations; most agree to 1e-9). The check allows about seven times that, and an
# absolute 1e-9 where a number is round-off around zero (a feasibility 4e-14 against 0).
QUICK_RTOL = 2e-5
QUICK_ATOL = 1e-9
gen = load_script(ROOT / "cases" / "afw_like" / "generate.py", "afw_like_generate")


@pytest.fixture(scope="module")
def case():
    return load_case(CASE)


def test_layout_matches_the_paper(case):
    m = model_of(case)
    # 12 structural + the fit's aerodynamic states (the paper: 4) + 12 actuator states
    assert m.pencil().N == 12 + m.rfa.n_states + 12 and case.rfa == {"method": "minimum-state", "auto": True}
    assert case.n == 6 and case.Ks[0, 0] == 0.0 and np.all(np.diag(case.Ks)[1:] > 0)  # roll + 5 elastic
    assert case.surfaces == ["LE_in", "TE_in", "LE_out", "TE_out"] and len(case.actuators) == 4
    assert [s.kind for s in case.sensors] == ["rate"] and case.units == "in-lb-s"


def test_open_loop_and_start_law_within_one_percent_of_the_exact_solution(case):
    """The case's fit (the automatic one) against the exact frequency-domain solution of its tabulated DLM
    Q(ik), computed here: open loop near 2 psi (the paper's AFW: 1.943 psi), the start law below q_d (the
    paper's: 1.382 psi < 1.5 psi); the first version of this case, on a 4-lag fit nothing checked, was
    17.6 % low on the open loop and 5.7 % low on the start law."""
    from omase.stability.frequency_domain import FDSystem, exact_flutter

    m = model_of(case)
    for G in (np.zeros((4, 1)), case.G):
        ss = flutter(m, case.q_max, G=G)
        ex = exact_flutter(FDSystem.from_case(case, G), case.q_max)
        # Seen: +0.21 % (open loop) and +0.02 % in q_f, below 0.1 % in omega_f; the limit, 0.5 %, is the automatic
        # fit's own target at the case's conditions (half the default 1 % verification tolerance).
        assert ss.q_f == pytest.approx(ex.q_f, rel=5e-3) and ss.omega_f == pytest.approx(ex.omega_f, rel=5e-3)
        if not G.any():  # a layout property of the AFW-like wing (not the AFW): open-loop flutter near 2 psi
            assert 1.5 < ex.q_f < 2.5
        else:
            assert ex.q_f < case.q_design


def test_table1_and_roll_requirement(case):
    rows = gen.table1(case, load_or_fit(case))
    eff = {name: e for name, _, e, _ in rows}
    # Like the AFW: trailing-edge surfaces lose effectiveness, leading-edge ones gain (wing twist).
    assert 0 < eff["TE_in"] < 1 and 0 < eff["TE_out"] < 1 and eff["LE_in"] > 1 and eff["LE_out"] > 1
    L2 = rows[1][3]
    L_req = gen.G2_START * L2
    assert case.G[1, 0] * L2 == pytest.approx(L_req)  # the start law meets Eq. 40 with surface 2 alone


def test_sensor_location_derivative_matches_central_differences(case):
    """Eq. 30: the roll-rate gyro moved along the span; its modal row (bending slopes) and their
    derivative come from the beam's shape functions; FD re-interpolates the row and re-solves."""
    from omase.analysis import sensitivities
    from omase.case import Sensor
    from omase.structure.beam import interpolate, modal_analysis

    bm = gen.beam()
    phi = modal_analysis(bm, gen.N_MODES).phi
    model = model_of(case)

    def at(y):
        it = interpolate(bm, phi, y)
        return model.with_(sensors=[Sensor("roll_rate", "rate", it["slope"], {"y": y}, {"y": it["dslope_dy"]})])

    # Inside an element: the slope is C1 across nodes but its derivative (curvature) jumps there.
    y0, h = 11.3, 1e-3
    analytic = sensitivities(at(y0), case.q_max, None)["d"]["q_f"]["sensor[roll_rate].y"]
    fd = (flutter(at(y0 + h), case.q_max).q_f - flutter(at(y0 - h), case.q_max).q_f) / (2 * h)
    assert analytic == pytest.approx(fd, rel=1e-5)
    assert abs(analytic) > 1e-4  # the location matters here


def test_case_with_sensor_location_and_design_round_trips(case, tmp_path):
    from omase.case import save_case

    again = load_case(save_case(case, tmp_path / "afw.yaml"))
    s0, s1 = case.sensors[0], again.sensors[0]
    assert s1.location == s0.location and np.array_equal(s1.modal_d["y"], s0.modal_d["y"])
    assert all(np.array_equal(again.design[k], v) for k, v in case.design.items())
    assert np.array_equal(again.Bs, case.Bs) and np.array_equal(again.Qc, case.Qc)


def test_table2_flutter_derivatives_unconstrained_and_constrained(case):
    """The paper's Table 2 at the start law: dq_f/dG_i (Eq. 18, 28) and dq_f/dG~_i (Eq. 41) against
    central differences of the full solver (the constrained ones with G2 re-solved from Eq. 40)."""
    study = load_script(ROOT / "cases" / "afw_like" / "study_start.py", "afw_like_study_start")
    t = study.table2(case)
    assert np.allclose(t["dq"], t["fd"], rtol=1e-5)
    keep = [0, 2, 3]
    assert np.allclose(t["dq_c"][keep], t["fd_c"][keep], rtol=1e-5)
    assert t["q_f"] < case.q_design


def test_flutter_only_design_path_follows_its_first_order_prediction(case):
    """A shortened flutter-margin-only path (3 steps): each step, sized by the previous point's Eq. 41
    derivative to raise q_f by 0.1 psi, does so to first order; the roll requirement holds throughout."""
    study = load_script(ROOT / "cases" / "afw_like" / "study_flutter_path.py", "afw_like_flutter_path")
    res = study.flutter_path(case, max_steps=3)
    qs = [p["q_f"] for p in res["path"]]
    assert len(qs) == 4 and all(b > a for a, b in zip(qs, qs[1:]))
    for p, (exp_q, _) in zip(res["path"][1:], res["expected"][1:]):
        # The first-order prediction misses by the second-order term: seen 0.013, 0.012, 0.011 psi.
        assert abs(p["q_f"] - exp_q) < 0.02
        G = p["G"][:, 0]
        assert G[0] == G[2] == 0.0 and G @ res["L"] == pytest.approx(res["L_req"], rel=1e-12)


def test_filter_joint_design_sits_on_a_switch_of_its_gain_margin(case):
    """The filter study's joint design (reports/afw_like/designs.json) is not a first-order optimum because the
    TE_in loop's GM+ is set by two crossings at once: tiny random changes of the ten filter parameters (1e-4 of each)
    move it between the roll-subsidence crossing at zero frequency and one near 45 rad/s (the reference: the margins
    of the core at those designs). The study's diagnosis says so, naming that loop and both frequencies."""
    import json
    import re

    from omase.om import problem_from_case
    from omase.om.verified import design_model
    from omase.stability.margins import margins

    frame = load_script(ROOT / "cases" / "afw_like" / "study_frame.py", "afw_like_study_frame")
    sf = load_script(ROOT / "cases" / "afw_like" / "study_filter.py", "afw_like_study_filter")
    rec = next(
        r
        for r in json.loads((ROOT / "reports" / "afw_like" / "designs.json").read_text())
        if r["study"] == "filter" and r["design"] == "gains and filters designed together"
    )
    c = sf.filtered(case)
    spec = gen.te_loops_spec(case) | dict(ks_rho=frame.GM_KS_RHO, law=True, law_bounds=(0.5, 2.0), fm_bound=True)
    p = problem_from_case(c, driver=om.ScipyOptimizeDriver(optimizer="SLSQP"), **spec)
    acts, sens = [a.surface for a in c.actuators], [x.name for x in c.sensors]
    law = np.array([rec["law"][n] for n, _, _ in c.law.parameters(acts, sens)])
    p.set_val("G", np.array(rec["G"]))
    p.set_val("law", law)
    p.run_model()
    p.set_val("FM_b", p.get_val("FM"))
    p.run_model()
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(6):
        p.set_val("law", law * (1 + 1e-4 * rng.standard_normal(law.size)))
        p.run_model()
        seen.add(round(margins(design_model(p), case.q_design, loops=[(1, 0)]).loops[0].gm_pos.omega, 0))
    assert 0.0 in seen and any(40 < w < 50 for w in seen), seen  # two crossings, the nearer one switching
    p.set_val("law", law)
    p.run_model()
    why = frame.gain_margin_switch(p)
    assert why is not None and re.search(r"TE_in <- roll_rate: at 0 and 4\d\.\d rad/s", why), why


def test_minimise_J_steepest_descent_short(case):
    """Two steepest-descent iterations of the paper's J (Eq. 42) with G1 = G3 = 0 from the first
    flutter-only point stable at q_d: J falls, the roll requirement holds (dependent G2)."""
    from omase.om import SteepestDescentDriver

    study = load_script(ROOT / "cases" / "afw_like" / "study_min_j.py", "afw_like_min_j")
    path = load_script(ROOT / "cases" / "afw_like" / "study_flutter_path.py", "afw_like_flutter_path").flutter_path(
        case, max_steps=8
    )["path"]
    G0 = path[study.start_step(path)]["G"]
    r = study.run(case, G0, ["TE_out"], lambda: SteepestDescentDriver(maxiter=2, step=0.01, disp=False))
    J0 = r["drivers"][0].history[0][2]
    assert r["J"][0] < J0 and r["FM"][0] > 0
    assert r["roll_moment"][0] == pytest.approx(r["L_req"], rel=1e-10)
    # Every accepted design was checked; the final one is verified against the exact solution.
    assert r["verified"] and r["record"]["q_f_exact"] == pytest.approx(r["q_f"][0], rel=1e-2)


def test_structural_basis_reproduces_the_case_and_the_fe_model(case):
    """The fixed modal basis with gauge and balance-mass variables (Eq. 25-26): at p0 it is the case's own
    Ms and Ks; its mass is the FE beam's mass at any p (linear); for a small change its frequencies agree
    with a fresh FE modal analysis."""
    from omase.structure.beam import modal_analysis
    from omase.structure.modification import modified_matrices

    basis, p0, lo, hi = gen.structural_basis()
    Ms, Ks, _ = modified_matrices(basis, p0)
    assert np.allclose(Ms, case.Ms, atol=1e-12 * np.abs(case.Ms).max())
    assert np.allclose(Ks, case.Ks, atol=1e-9 * np.abs(case.Ks).max())
    assert np.all(lo <= p0) and np.all(p0 <= hi)
    p = np.array([1.04, 0.97, 1.02, 0.98, 0.1])
    assert basis.mass(p) == pytest.approx(gen.wing_mass(gen.fe_beam(p)), rel=1e-12)
    Ms, Ks, _ = modified_matrices(basis, p)
    w_basis = np.sqrt(np.sort(np.abs(np.linalg.eigvals(np.linalg.solve(Ms, Ks)).real)))[1:]
    w_fe = modal_analysis(gen.fe_beam(p), gen.N_MODES).omega[1:]
    # Rayleigh-Ritz: the fixed basis is a subspace of the FE model's, so its frequencies bound the FE ones
    # from above; close for a small change.
    assert np.all(w_basis >= w_fe * (1 - 1e-9)) and np.all(w_basis <= 1.01 * w_fe)


def test_mass_penalised_objective_gradient_matches_central_differences(case):
    """check_totals of J + w (m - m0)/m0 with respect to gains and structural variables, through the whole
    group (flutter, margins, dependent gain with the elastic L_delta of the current structure)."""
    from omase.om import problem_from_case

    basis, p0, lo, hi = gen.structural_basis()
    p = problem_from_case(
        case,
        driver=om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=1, disp=False),
        objective="J_mass",
        gains=[("TE_in", "roll_rate"), ("TE_out", "roll_rate")],
        dependent="TE_in",
        roll=gen.roll_spec(case),
        loops=[(1, 0), (3, 0)],
        basis=basis,
        struct_bounds=(lo, hi),
        mass_penalty=1.0,
    )
    G = case.G.copy()
    G[1, 0], G[3, 0] = -0.062, -0.0323
    p.set_val("G", G)
    p.set_val("p_struct", [1.1, 0.95, 1.05, 1.0, 0.2])
    p.run_model()
    assert p.get_val("J_mass")[0] == pytest.approx(
        p.get_val("J")[0] + (basis.mass(p.get_val("p_struct")) - basis.mass0) / basis.mass0, rel=1e-12
    )
    # Entry by entry, with respect to the design variables (TE_out's gain, the five structural ones).
    step = 1e-6
    data = p.check_totals(of=["J_mass"], wrt=["G", "p_struct"], method="fd", form="central", step=step, out_stream=None)
    # A central difference carries the round-off of J over the step: J comes from eigen-solutions and root brackets
    # whose last digits move with the BLAS, about 15 ulp (3e-9 absolute seen at this step on the small p_struct[3]
    # entry, 0.019; 1.6e-7 of it relative). Limit: 1e-7 relative plus 100 ulp of J over the step (1.9e-8).
    floor = 100 * np.finfo(float).eps * p.get_val("J_mass")[0] / step
    for key, d in data.items():
        J, fd = np.ravel(d["J_rev"] if "J_rev" in d else d["J_fwd"]), np.ravel(d["J_fd"])
        assert np.all(np.abs(J - fd) <= 1e-7 * np.abs(fd) + floor), (key, J, fd)


def test_design_quick_runs_every_study_and_writes_the_readme(tmp_path):
    """`omase design --quick` (a few iterations per optimisation): every study's report and the README."""
    import subprocess
    import sys

    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "omase.cli",
            "design",
            str(ROOT / "cases" / "afw_like"),
            "--quick",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    assert r.returncode in (0, 3), r.stdout + r.stderr  # 3: a final design of the shortened runs not verified
    assert "[9/9]" in r.stdout and "summary:" in r.stdout  # 7 studies, the structure study in two parts and its report
    text = (tmp_path / "README.md").read_text()
    for name in ("afw_like.md", "start.md", "flutter_path.md", "min_j.md", "structure.md", "ks.md", "filter.md"):
        assert (tmp_path / name).is_file(), name
    for section in (
        "Table 2",
        "Figs. 3-7",
        "Table 3",
        "structure/control",
        "KS damping",
        "fresh modal analysis",
        "dynamic control law",
    ):
        assert section in text, section
    for png in ("min-j-steps.png", "min-j-g4.png", "structure-trade.png", "ks.png", "flutter-path.png", "filter.png"):
        assert (tmp_path / png).stat().st_size > 10000, png
    import json

    designs = json.loads((tmp_path / "designs.json").read_text())
    keys = {"study", "design", "G", "q_f", "omega_f", "q_f_exact", "omega_f_exact", "margins"}
    assert designs and all(keys <= set(d) for d in designs)
    assert {d["study"] for d in designs} == {"start", "flutter_path", "min_j", "structure", "ks", "filter"}
    # A reported design's exact flutter point, recomputed here from the case's tables and the design's gains
    # (the start law: the case's own structure).
    from omase.stability.frequency_domain import FDSystem, exact_flutter

    case = load_case(CASE)
    start = next(d for d in designs if d["study"] == "start")
    ex = exact_flutter(FDSystem.from_case(case, np.array(start["G"])), case.q_max)
    assert start["q_f_exact"] == pytest.approx(ex.q_f, rel=1e-6)
    assert start["q_f"] == pytest.approx(ex.q_f, rel=5e-3)  # the automatic fit's target at the case's own gains
    # Every record carries the clearance of omase analyse and its lowest instability of any kind; a TE-only design
    # is judged on its exact lowest instability, recomputed here from the tables (flutter or divergence).
    assert all({"cleared", "reasons", "lowest_instability"} <= set(d) for d in designs)
    te = next(d for d in designs if d["study"] == "min_j" and d["design"].startswith("min J, G1 = G3 = 0"))
    ex = exact_flutter(FDSystem.from_case(case, np.array(te["G"])), case.q_max)
    li = te["lowest_instability"]
    assert li["kind_exact"] == ex.kind and li["q_exact"] == pytest.approx(ex.q_inst, rel=1e-6)
    if ex.q_inst < 1.44 * case.q_design:
        assert not te["cleared"] and any(li["kind_exact"] in r for r in te["reasons"])
    assert all("optimality" in d for d in designs if d["study"] in ("min_j", "structure", "ks", "filter"))
    # A filter design's exact flutter point, recomputed with its filters' transfer functions (designs.json
    # names every filter parameter): the exact value the report shows belongs to the law it lists.
    import copy

    from omase.control_law import Block, ControlLaw, Loop

    held = next(d for d in designs if d["study"] == "filter" and d["design"] == "filters held at their start")
    law = held["law"]

    def chain(act):
        p = {k.split(".", 1)[1]: v for k, v in law.items() if k.startswith(f"law[{act}<-roll_rate].")}
        return [
            Block("notch", {x: p[f"notch.{x}"] for x in ("omega", "zeta_zero", "zeta_pole")}),
            Block("lowpass2", {x: p[f"lowpass2.{x}"] for x in ("omega", "zeta")}),
        ]

    fc = copy.copy(case)
    fc.law = ControlLaw([Loop(1, 0, chain("TE_in")), Loop(3, 0, chain("TE_out"))])
    ex = exact_flutter(FDSystem.from_case(fc, np.array(held["G"])), case.q_max)
    assert (ex.q_f is None) == (held["q_f_exact"] is None)
    if ex.q_f is not None:
        assert held["q_f_exact"] == pytest.approx(ex.q_f, rel=1e-6)
    # The same answer on every machine: the committed quick run (`omase design --quick --out
    # reports/afw_like-quick`) and this one agree on every design, verdict and kind, and on every number within
    # QUICK_RTOL (compare_designs.py, which also reads the numbers inside the reasons).
    cmp = load_script(ROOT / "cases" / "afw_like" / "compare_designs.py", "afw_like_compare_designs")
    ref = json.loads((ROOT / "reports" / "afw_like-quick" / "designs.json").read_text())
    diffs = cmp.compare(designs, ref, QUICK_RTOL, QUICK_ATOL)
    assert not diffs, "\n".join(diffs[:20])
