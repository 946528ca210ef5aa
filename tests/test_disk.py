"""Disk margins (omase.stability.disk) against python-control's disk_margins (SISO, and MIMO through slycot's
mu bound), against the exact frequency-domain disk margins of the tabulated Q(ik), and their derivatives
against central differences of the whole computation."""

from __future__ import annotations

import json
import subprocess
import sys

import control
import numpy as np
import pytest

from omase.analysis import disk_sensitivities, model_of
from omase.case import load_case
from omase.stability.disk import disk_analysis, disk_geometry, mu_upper
from omase.stability.frequency_domain import FDSystem, exact_disk_margins
from omase.verification import TOLERANCE, check_disk
from omase_test_support import CASES, ROOT

AFW = ROOT / "cases" / "afw_like" / "afw_like.yaml"


def _afw_design():
    """The AFW-like wing with four loops closed, stable at q_d (the reference minimum-J steepest-descent gains)."""
    case = load_case(AFW)
    G = np.array([[0.01864669], [-0.00565532], [0.02208281], [-0.02612833]])
    return case, model_of(case).with_(G=G)


def _control_loop(pencil, q, G, i):
    """python-control state space of the loop at actuator i with the others closed: L = -K_i P_i."""
    Gc = G.copy()
    Gc[i] = 0.0
    F, E = pencil.closed(q, Gc)
    A = np.linalg.solve(E, F)
    B = np.linalg.solve(E, pencil.B[:, [i]])
    C, D = pencil.Cv + pencil.Ca @ A, pencil.Ca @ B
    K = pencil.gains(G)[[i]]
    return control.ss(A, B, -K @ C, -K @ D)


def test_siso_disk_margins_equal_python_control_and_the_exact_ones():
    """ASE section at 40 kPa, skew 0 and +-0.5: python-control on a 20000-point grid gives alpha within its grid
    error (seen 1.2e-7, ours the refined peak, never larger), the same gain and phase margins; the exact disk
    size of the tabulated Q(ik) within 1e-4 (seen 7.8e-5)."""
    case = load_case(CASES / "ase.yaml")
    m = model_of(case)
    P = m.pencil()
    L = _control_loop(P, case.q_design, m.G, 0)
    w = np.geomspace(1.0, 3000.0, 20000)
    for skew in (0.0, 0.5, -0.5):
        d = disk_analysis(m, case.q_design, sigma=skew).loops[0]
        DM, DGM, DPM = control.disk_margins(L, w, skew=skew)
        assert d.alpha <= DM * (1 + 1e-12) and d.alpha == pytest.approx(DM, rel=1e-6)
        assert min(-d.gm_lo_db, d.gm_hi_db) == pytest.approx(DGM, rel=1e-6)
        assert d.pm_deg == pytest.approx(DPM, rel=1e-6)
    d = disk_analysis(m, case.q_design).loops[0]
    assert d.pm_deg == pytest.approx(np.degrees(2 * np.arctan(d.alpha / 2)), rel=1e-12)  # skew 0
    exact = exact_disk_margins(FDSystem.from_case(case), case.q_design, [0])[0][0]
    assert d.alpha == pytest.approx(exact, rel=1e-4)


def test_four_loops_at_a_time_and_at_once_equal_python_control():
    """AFW-like wing, four loops: loop at a time against python-control on each loop with the others closed (at
    our peak frequency equal to 1e-7; its 2000-point grid minimum never below ours); all at once: our D-scaled
    bound at the peak equals slycot's AB13MD (the bound python-control uses) to 1e-9, python-control at our peak
    to 1e-7, and its grid minimum is not below ours."""
    from slycot import ab13md

    case, m = _afw_design()
    P = m.pencil()
    q = case.q_design
    res = disk_analysis(m, q)
    assert res.stable and len(res.loops) == 4 and res.multi is not None
    w = np.geomspace(1.0, 3000.0, 2000)
    for d in res.loops:
        L = _control_loop(P, q, m.G, d.loop)
        DM, _, _ = control.disk_margins(L, w)
        at_peak = control.disk_margins(L, np.array([d.omega]), returnall=True)[0][0]
        # python-control evaluates L through E^-1 F: seen 1.4e-8 apart at the same frequency.
        assert d.alpha == pytest.approx(at_peak, rel=1e-7) and d.alpha <= DM * (1 + 1e-9)
    X = res.system.S(res.multi.omega) - 0.5 * np.eye(4)
    assert mu_upper(X)[0] == pytest.approx(ab13md(X, np.array([1] * 4), np.array([2] * 4))[0], rel=1e-9)
    F, E = P.closed(q, np.zeros_like(m.G))
    A = np.linalg.solve(E, F)
    B = np.linalg.solve(E, res.system.Bs)
    K = res.system.K
    Lm = control.ss(A, B, -K @ (P.Cv + P.Ca @ A), -K @ (P.Ca @ B))
    DM, _, _ = control.disk_margins(Lm, w)
    at_peak = control.disk_margins(Lm, np.array([res.multi.omega]), returnall=True)[0][0]
    assert res.multi.alpha == pytest.approx(at_peak, rel=1e-7) and res.multi.alpha <= DM * (1 + 1e-9)
    assert res.multi.alpha <= min(d.alpha for d in res.loops)  # all at once is never better than one at a time
    # How tight the upper bound is: a lower bound of mu, max over diagonal phase rotations U of the spectral radius
    # of X U (an independent algorithm), meets it at the peak (seen 2e-15 apart): the multiloop margin is exact here.
    from scipy.optimize import minimize

    rng = np.random.default_rng(0)
    lower = 0.0
    for _ in range(12):
        r = minimize(
            lambda th: -np.max(np.abs(np.linalg.eigvals(X * np.exp(1j * np.r_[0.0, th])[None, :]))),
            rng.uniform(-np.pi, np.pi, 3),
            method="Nelder-Mead",
            options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 4000},
        )
        lower = max(lower, -r.fun)
    assert lower <= mu_upper(X)[0] * (1 + 1e-12) and lower == pytest.approx(1 / res.multi.alpha, rel=1e-9)


def test_two_loop_mu_bound_is_the_perron_scaling_and_equals_slycot():
    """Two loops: the D-scaled bound in closed form (the Perron scaling, no search) equals slycot's AB13MD on random
    complex matrices, and the grid estimate of the peak search (perron_bound) is the same number."""
    from slycot import ab13md

    from omase.stability.disk import perron_bound

    rng = np.random.default_rng(2)
    for _ in range(20):
        X = rng.normal(size=(2, 2)) + 1j * rng.normal(size=(2, 2))
        X[0, 1] *= 10.0 ** rng.uniform(-3, 3)  # unbalanced: the scaling matters
        mu, D, u, v = mu_upper(X)
        ref = ab13md(X, np.array([1, 1]), np.array([2, 2]))[0]
        # AB13MD iterates to its own tolerance: seen 3e-14 apart
        assert mu == pytest.approx(ref, rel=1e-10)
        assert perron_bound(X) == pytest.approx(mu, rel=1e-12)
        Y = (D[:, None] * X) / D[None, :]
        assert np.allclose(Y @ v, mu * u, rtol=0, atol=1e-12 * mu)  # u, v: the top singular pair of D X D^-1


def test_the_exact_check_of_disk_margins():
    """State space against the tabulated Q(ik): within the margin tolerances on every committed loop case and
    the four-loop design (seen: alpha within 0.3 %)."""
    for path in (CASES / "ase.yaml", CASES / "ase_filtered.yaml", CASES / "ase_matrix.yaml"):
        case = load_case(path)
        m = model_of(case)
        items, problems = check_disk(m, disk_analysis(m, case.q_design), dict(TOLERANCE))
        assert items and not problems, problems
    case, m = _afw_design()
    res = disk_analysis(m, case.q_design)
    items, problems = check_disk(m, res, dict(TOLERANCE))
    assert len(items) == 5 and not problems, problems
    for d, it in zip([*res.loops, res.multi], items):
        assert d.alpha == pytest.approx(it["alpha_exact"], rel=5e-3)


def test_disk_margin_derivatives_match_central_differences():
    """d alpha (each loop and all at once) with respect to gains, actuators, structure and sensors, against central
    differences of the whole computation (peak search included)."""
    from omase.case import Sensor

    case, m = _afw_design()
    q = case.q_design
    d = disk_sensitivities(m, q)
    assert set(d) == {"disk_alpha[0,0]", "disk_alpha[1,0]", "disk_alpha[2,0]", "disk_alpha[3,0]", "disk_alpha"}

    def alphas(mm):
        r = disk_analysis(mm, q)
        return {f"disk_alpha[{x.loop},0]": x.alpha for x in r.loops} | {"disk_alpha": r.multi.alpha}

    variations = []
    for i in range(4):
        h = 1e-7
        Gp, Gm = m.G.copy(), m.G.copy()
        Gp[i, 0] += h
        Gm[i, 0] -= h
        variations.append((f"G[{i},0]", m.with_(G=Gp), m.with_(G=Gm), h))
    a = m.actuators[3]
    for p in ("omega", "zeta"):
        h = 1e-6 * getattr(a, p)
        up = [
            x
            if k != 3
            else type(a)(a.surface, a.a, a.omega + (h if p == "omega" else 0), a.zeta + (h if p == "zeta" else 0))
            for k, x in enumerate(m.actuators)
        ]
        dn = [
            x
            if k != 3
            else type(a)(a.surface, a.a, a.omega - (h if p == "omega" else 0), a.zeta - (h if p == "zeta" else 0))
            for k, x in enumerate(m.actuators)
        ]
        variations.append((f"actuator[{a.surface}].{p}", m.with_(actuators=up), m.with_(actuators=dn), h))
    des = case.design
    # Two of the case's structural design variables (Eq. 25-26). The peak search settles alpha to ~1e-12 and the
    # slope of loop 0 to EI_0 is only 1.6e-5: a step of 1e-3 (FD 5e-6 from the analytic value; 2e-5 at <= 1e-4).
    for i in (0, 7):
        h = 1e-3
        up = m.with_(Ks=m.Ks + h * des["dKs"][i], Ms=m.Ms + h * des["dMs"][i], Mc=m.Mc + h * des["dMc"][i])
        dn = m.with_(Ks=m.Ks - h * des["dKs"][i], Ms=m.Ms - h * des["dMs"][i], Mc=m.Mc - h * des["dMc"][i])
        variations.append((f"struct[{des['names'][i]}]", up, dn, h))
    s = m.sensors[0]
    for k in (1, 2):
        h = 1e-6
        rows = []
        for sign in (1, -1):
            row = s.modal.copy()
            row[k] += sign * h
            rows.append(m.with_(sensors=[Sensor(s.name, s.kind, row)]))
        variations.append((f"sensor[{s.name}].c[{k}]", *rows, h))
    worst = 0.0
    for name, mp, mm, h in variations:
        p, n = alphas(mp), alphas(mm)
        for out in d:
            fd = (p[out] - n[out]) / (2 * h)
            err = abs(d[out][name] - fd) / (abs(fd) + 1e-8 * p[out])
            if err > worst:
                worst, where = err, (out, name, d[out][name], fd)
    assert worst < 1e-5, where  # seen 5.5e-6: the EI_0 slope of loop 0, FD-limited


def test_disk_geometry_at_skew_zero_is_the_symmetric_disk():
    """docs/conventions.md: gain range [(2 - a)/(2 + a), (2 + a)/(2 - a)], phase margin 2 atan(a/2)."""
    for a in (0.1, 0.6646, 1.5):
        lo, hi, pm = disk_geometry(a, 0.0)
        assert hi == pytest.approx(20 * np.log10((2 + a) / (2 - a)), rel=1e-14) and lo == pytest.approx(-hi)
        assert pm == pytest.approx(np.degrees(2 * np.arctan(a / 2)), rel=1e-12)
    assert disk_geometry(0.6646, 0.0)[1] == pytest.approx(6.0, abs=1e-3)  # +-6 dB is alpha = 0.6646
    assert disk_geometry(2.5, 0.0)[1] is None  # the disk reaches infinite gain


def test_cli_disk_json_contract_and_a_bad_skew(tmp_path):
    exe = [sys.executable, "-m", "omase.cli", "margins", str(CASES / "ase.yaml"), "--disk", "--json"]
    r = subprocess.run(exe, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    disk = json.loads(r.stdout)["disk"]
    assert set(disk) == {"skew", "q_design", "stable", "loops", "multiloop"} and disk["multiloop"] is None
    lp = disk["loops"][0]
    assert set(lp) == {"actuator", "sensor", "alpha", "omega", "gm_low_db", "gm_high_db", "pm_deg", "alpha_exact"}
    assert lp["alpha"] == pytest.approx(lp["alpha_exact"], rel=1e-4)
    bad = subprocess.run(exe + ["--skew", "1.5"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--skew" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_the_peak_search_finds_a_narrow_resonance_beside_a_rippled_one():
    """A narrow resonance (half-power width 0.2 % of its frequency) that the grid straddles must not be crowded out
    by the many grid maxima of a lower, rippled resonance (a notch beside a structural mode, as in the AFW-like
    filter study, where the multiloop search once refined only maxima around the notch and missed the
    flutter-mode peak: alpha 0.648 instead of 0.559). The reference is a brute-force maximum on a 3e-6 rad/s
    grid around the narrow peak."""
    from omase.stability.peaks import peak as _peak

    def fun(w):
        narrow = 5.0 / np.sqrt(1 + ((w - 233.6) / 0.25) ** 2)
        rippled = (2.5 + 0.5 * np.cos(150 * np.log(w))) / np.sqrt(1 + ((w - 69.0) / 6.0) ** 2)
        return narrow + rippled

    x = np.linspace(232.0, 235.0, 1_000_001)
    top = float(np.max(fun(x)))
    for seeds in ([], [233.6]):  # without and with the frequency given (the exact check gives the state-space peak)
        w, v = _peak(fun, 0.4, 1100.0, seeds=seeds)
        assert abs(w - x[np.argmax(fun(x))]) < 1e-4 and abs(v - top) < 1e-9 * top
        # the cheap-estimate path: fine differs from fun (here an upper estimate 10 % above it)
        w, v = _peak(lambda t: 1.1 * fun(t), 0.4, 1100.0, fine=fun, seeds=seeds)
        assert abs(v - top) < 1e-9 * top


def test_disk_outputs_at_an_unstable_design_continue_through_zero_with_a_gradient():
    """DiskMarginsComp at q_d above the flutter point (ase2, 75 kPa): every disk output is -sigma of the most
    unstable root (computed here from numpy's eigenvalues of E^-1 F), its totals match central differences, and
    across the stability boundary in q_d the output is continuous: both sides go to 0 with the distance."""
    import os

    from omase.om import problem_from_case
    from omase.stability.damping import reference_frequency
    from omase_test_support import fd_check

    os.environ.setdefault("OPENMDAO_REPORTS", "0")
    # both gains free (no dependent gain): the closed loop is the same at every q_d, so the boundary is a property
    # of the pencil alone
    spec = dict(gains=[("flap_in", "pitch_rate"), ("flap_out", "pitch_rate")], loops=[(0, 0), (1, 0)], disk={})
    p = problem_from_case(CASES / "ase2.yaml", q_design=75000.0, **spec)
    p.set_val("G", np.array([[0.045], [0.015]]))
    p.run_model()
    case = load_case(CASES / "ase2.yaml")
    m = p.model.ase.options["model"]
    G = np.array(p.get_val("G_closed"), float)
    F, E = m.pencil().closed(75000.0, G)
    lam = np.linalg.eigvals(np.linalg.solve(E, F))
    lam = lam[np.abs(lam) > 1e-8 * np.abs(lam).max()]
    w = reference_frequency(case.Ms, case.Ks)
    sigma = np.max(lam.real / np.sqrt(np.abs(lam) ** 2 + w**2))
    assert sigma > 0
    for out in ("disk_alpha", "disk_alpha_multi"):
        assert np.allclose(p.get_val(out), -sigma, rtol=1e-9), out
    worst, report = fd_check(p, ["disk_alpha", "disk_alpha_min"], ["G", "actuator_zeta", "q_design"])
    assert worst <= 1.0, report
    # the boundary: bisect q_d between a stable 40 kPa and the unstable 75 kPa, then step either side
    from omase.stability.margins import nominal_stable

    lo, hi = 40000.0, 75000.0
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if nominal_stable(m.pencil(), mid, G) else (lo, mid)

    def at(q):
        p.set_val("q_design", q)
        p.run_model()
        return float(p.get_val("disk_alpha_multi")[0]), float(p.get_val("disk_alpha_min")[0])

    runs = {q: at(q) for q in (lo * (1 - 1e-4), lo, hi, hi * (1 + 1e-4))}
    vals = {q: r[0] for q, r in runs.items()}
    assert vals[lo] > 0 > vals[hi] and max(abs(vals[lo]), abs(vals[hi])) < 1e-6, vals
    assert vals[lo * (1 - 1e-4)] > vals[lo] and vals[hi * (1 + 1e-4)] < vals[hi]  # monotone through the boundary
    # the KS minimum carries its bias ln(3)/200 on both sides alike: continuous too
    assert abs(runs[lo][1] - runs[hi][1]) < 1e-6
