"""Gain and phase margins at q_d (Eq. 11-12) against the exact broken-loop frequency-domain answer."""

from __future__ import annotations

import numpy as np
import pytest

from omase.stability.frequency_domain import exact_margins
from omase.stability.margins import margins

KEYS = ("gm_pos", "gm_neg", "pm_pos", "pm_neg")


def _compare(model, exact_sys, q_d):
    res = margins(model, q_d)
    assert res.stable
    checked = 0
    for lp in res.loops:
        ex = exact_margins(exact_sys, q_d, lp.i, lp.j)
        for key in KEYS:
            m, e = getattr(lp, key), ex[key]
            if e is None:
                assert m.value is None, (lp.sensor, key)
                continue
            # Seen at 40 kPa: 0.0005 dB, 0.011 deg, 2.3e-5 in omega; limits a few times that.
            tol = 0.002 if key.startswith("gm") else 0.03  # dB / deg
            assert m.value == pytest.approx(e[0], abs=tol), (lp.sensor, key)
            assert m.omega == pytest.approx(e[1], rel=1e-4), (lp.sensor, key)
            checked += 1
    return res, checked


def test_ase_section_margins_match_exact(ase_model, ase_exact, ase_case):
    res, checked = _compare(ase_model, ase_exact, ase_case.q_design)
    assert checked == 3  # GM+, PM+, PM- exist; GM- does not (open loop is stable at q_d)
    lp = res.loops[0]
    assert lp.gm_neg.value is None and lp.gm_pos.value > 0 and lp.pm_pos.value > 0 > lp.pm_neg.value


def test_two_loop_margins_break_one_gain_only(ase_model_two_sensors, ase_exact):
    m = ase_model_two_sensors
    from dataclasses import replace

    sysfd = replace(ase_exact, sensors=m.sensors, G=m.G)
    res, checked = _compare(m, sysfd, 40000.0)
    assert len(res.loops) == 2 and checked == 4  # pitch GM+, PM+, PM-; plunge GM+ (exact: no others)


def test_margins_json_contract_and_unstable_nominal(ase_model):
    js = margins(ase_model, 40000.0).to_json()
    assert set(js) == {"q_design", "loops"}
    assert set(js["loops"][0]) == {
        "actuator",
        "sensor",
        "gain",
        "gm_pos_db",
        "gm_pos_omega",
        "gm_neg_db",
        "gm_neg_omega",
        "pm_pos_deg",
        "pm_pos_omega",
        "pm_neg_deg",
        "pm_neg_omega",
    }
    # Beyond the closed-loop flutter point the nominal loop is unstable: no margin is defined, unless the
    # restoring changes are asked for (the optimiser's way back); then only those that restore stability.
    res = margins(ase_model, 70000.0)
    assert not res.stable
    assert all(getattr(res.loops[0], k).value is None for k in KEYS)
    back = margins(ase_model, 70000.0, restoring=True).loops[0]
    assert back.gm_neg.value > 0 and back.gm_neg.restoring and back.gm_pos.value is None


def test_zero_gains_have_no_loop(ase_model_two_sensors):
    m = ase_model_two_sensors.with_(G=np.array([[0.03, 0.0]]))
    res = margins(m, 40000.0)
    assert [(lp.i, lp.j) for lp in res.loops] == [(0, 0)]


def _first_gain_crossing(pencil, q, G, i, j, t_end):
    """Brute force, independent of omase's crossing search: the largest real part of the closed-loop roots (neutral
    ones at the origin left out) on a fine grid of ln(kappa), then bisection on its first sign change."""
    from scipy.linalg import eigvals

    def worst(t):
        Gt = G.copy()
        Gt[i, j] *= np.exp(t)
        F, E = pencil.closed(q, Gt)
        lam = eigvals(F, E)
        lam = lam[np.abs(lam) >= 1e-8 * np.max(np.abs(lam))]
        return float(np.max(lam.real))

    grid = np.linspace(0.0, t_end, 801)
    vals = [worst(t) for t in grid]
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if fa < 0 <= fb:
            for _ in range(60):
                m = 0.5 * (a + b)
                a, b = (m, b) if worst(m) < 0 else (a, m)
            return 0.5 * (a + b)
    return None


def test_afw_gain_margins_from_the_return_ratio_match_a_brute_force_scan():
    """All four AFW-like loops closed with mixed signs: the GM+ of LE_in, LE_out and the GM- of TE_out are reached
    by a real root through the origin (omega = 0), the others by oscillatory roots; every one must equal the first
    sign change of max Re(lambda) on a fine kappa grid."""
    from omase.analysis import model_of
    from omase.case import load_case

    case = load_case("cases/afw_like/afw_like.yaml")
    model = model_of(case)
    G = np.array([[-0.06493941724153614], [-0.010699689562164189], [-0.0033517922974665576], [-0.05444177365806743]])
    res = margins(model, case.q_design, G)
    assert res.stable
    zero_frequency = 0
    for lp in res.loops:
        for key, t_end in (("gm_pos", np.log(100.0)), ("gm_neg", -np.log(100.0))):
            t = _first_gain_crossing(res.pencil, case.q_design, G, lp.i, lp.j, t_end)
            m = getattr(lp, key)
            if t is None:
                assert m.value is None, (lp.actuator, key)
                continue
            # The zero-frequency crossings are a near-double root at the origin (omega ~5e-5 rad/s), whose computed
            # real part is noisy to ~1e-6 there: the brute-force bisection ended 2.1e-6 dB from omase's refined
            # crossing (where Re lambda = -9e-12); 1e-5 dB is a few times that.
            assert m.value == pytest.approx(20 * t / np.log(10), abs=1e-5), (lp.actuator, key)
            zero_frequency += m.omega < 1e-6
    assert zero_frequency == 3


def test_each_axis_zero_is_refined_once_and_stops_at_round_off(monkeypatch):
    """The return-ratio pencil's zeros come in pairs s, -conj(s) with the same omega: each omega is refined once (the
    code before refined both: 35 refinements on this model for 19 omegas), and a refinement that reaches round-off
    stops there (before, high-frequency zeros, where |g| is 1e-3..1e-7, ran all 12 Newton LUs with their steps
    stalled at 1e-13..1e-11 of omega). Seen: 70 LUs in all, the code before 144; limit 100. The margins themselves
    the brute-force test above checks."""
    import scipy.linalg as sla

    from omase.analysis import model_of
    from omase.case import load_case
    from omase.stability import margins as mg

    case = load_case("cases/afw_like/afw_like.yaml")
    model = model_of(case)
    G = np.array([[0.16], [-0.0255], [-0.0722], [-0.0127]])
    groups, lus = [], [0]  # the starting omegas of each call of _axis_roots (one family and kind), LUs in all
    axis_roots, refine, lapack = mg._axis_roots, mg._refined_axis_root, sla.lapack.get_lapack_funcs

    def counted(names, arrays):
        getrf, getrs = lapack(names, arrays)

        def getrf_counted(*a, **k):
            lus[0] += 1
            return getrf(*a, **k)

        return getrf_counted, getrs

    def grouped(fam):
        groups.append([])
        return axis_roots(fam)

    def recorded(A, b, C, d, gn, kind, w, eye, *rest):
        groups[-1].append(w)
        return refine(A, b, C, d, gn, kind, w, eye, *rest)

    monkeypatch.setattr(mg, "_axis_roots", grouped)
    monkeypatch.setattr(mg, "_refined_axis_root", recorded)
    monkeypatch.setattr(sla.lapack, "get_lapack_funcs", counted)
    margins(model, case.q_design, G, loops=[(1, 0), (3, 0)])
    starts = [w for g in groups for w in g]
    assert starts
    for g in groups:
        w = np.sort(g)
        assert np.all(np.diff(w) > 1e-9 * w[1:]), w
    assert lus[0] <= 100, (lus[0], len(starts))
