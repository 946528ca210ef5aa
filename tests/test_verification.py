"""The exact check of state-space answers (omase.verification) and the automatic fit it drives (omase.autofit).

References: the exact frequency-domain solution computed here on the same tabulated Q(ik) (independent of the
rational approximation), and docs/benchmarks.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from omase.analysis import model_of
from omase.autofit import auto_fit
from omase.case import load_case
from omase.fits import fit_case
from omase.stability.flutter import flutter, matched_flutter
from omase.stability.frequency_domain import FDSystem, exact_flutter, exact_margins
from omase.stability.margins import margins
from omase.statespace import ASEModel
from omase.verification import TOLERANCE, check_flutter, verify
from omase_test_support import ROOT

AFW = ROOT / "cases" / "afw_like" / "afw_like.yaml"
# goland_structure.yaml is a 20-vector basis (modes to 9000 rad/s, k = 59) that is analysed through the design modes of
# each design, never fitted whole (docs/structure.md: no fit of all 20 vectors holds); its design modes' fit is
# verified in tests/cases/test_goland_structure.py.
DESIGN_MODE_BASES = {"goland_structure.yaml"}
CASES = sorted(
    p for p in (ROOT / "cases").glob("*/*.yaml") if p.parent.name != "sweeps" and p.name not in DESIGN_MODE_BASES
)


@pytest.fixture(scope="module")
def afw():
    return load_case(AFW)


@pytest.mark.parametrize("path", CASES, ids=lambda p: p.stem)
def test_every_committed_case_is_verified(path):
    """Default fits of every case in cases/: flutter at the case's V (and at its density, when it has one) and the
    margins at q_d agree with the exact solution within the CONVENTIONS tolerance, nothing missed."""
    case = load_case(path)
    m = model_of(case)
    fr = flutter(m, case.q_max)
    mr = margins(m, case.q_design) if (case.q_design and case.G.any()) else None
    v = verify(m, fr, mr)
    assert v.ok, v.problems
    if case.density is not None:
        vm = verify(m, matched_flutter(m, case.density, case.q_max))
        assert vm.ok, vm.problems


def test_a_fit_that_misses_the_flutter_mode_is_caught():
    """The first version of the NASTRAN importer's default (6 lags to k = 2, no exact point) jumps to the 9.9 Hz hump
    mode at 534 m/s (docs/benchmarks.md section 4): the check names the missed exact crossing and both q_f."""
    case = load_case(ROOT / "cases" / "bah" / "bah.yaml")
    case.rfa = {"method": "minimum-state", "auto": False, "n_lags": 6, "k_max": 2.0}
    m = ASEModel.from_case(case, fit_case(case))
    v = verify(m, matched_flutter(m, 1.225, case.q_max))
    assert not v.ok
    assert v.V_f_exact == pytest.approx(394.14, abs=0.005) and v.q_f_error > 0.3
    assert v.missed and v.missed[0]["q"] == pytest.approx(v.q_f_exact, rel=1e-12)
    assert any(p.startswith("q_f = ") and "(exact)" in p for p in v.problems)
    assert any(p.startswith("missed:") for p in v.problems)


def test_the_unchecked_four_lag_afw_fit_is_caught(afw):
    """The AFW-like case's first fit (4 lags, default range, nothing checked): the open loop 17.6 % low and the start
    law 5.7 % low against the exact solution; the roll-damping term at k = 0.02 wrong."""
    afw.rfa = {"method": "minimum-state", "auto": False, "n_lags": 4}
    m = ASEModel.from_case(afw, fit_case(afw))
    for G, low in ((np.zeros((4, 1)), 0.15), (afw.G, 0.04)):
        v = verify(m, flutter(m, afw.q_max, G=G))
        assert not v.ok and v.q_f_error < -low


def test_a_model_without_tables_says_so(afw):
    m = model_of(afw).with_(gaf=None)
    v = verify(m, flutter(m, afw.q_max))
    js = v.to_json()
    assert js["ok"] is False and "no tabulated or analytic Q(ik)" in js["reason"]
    assert set(js) >= {"method", "ok", "tolerance", "q_f_exact", "missed", "loops"}


def test_critical_points_only_agree_with_the_full_sweep(ase_case, ase_model):
    """The large-model path checks the exact crossing nearest the state-space q_f: the same exact answer as the
    full sweep to the refinement's tolerance (brentq 1e-12 in omega)."""
    fr = flutter(ase_model, ase_case.q_max)
    full = check_flutter(ase_model, fr, dict(TOLERANCE))
    crit = check_flutter(ase_model, fr, dict(TOLERANCE), full=False)
    assert full.ok and crit.ok and crit.scope == "critical points"
    assert crit.q_f_exact == pytest.approx(full.q_f_exact, rel=1e-8)
    assert crit.omega_f_exact == pytest.approx(full.omega_f_exact, rel=1e-8)


def test_tolerance_from_the_case_analysis_section(tmp_path, ase_case):
    from omase.case import save_case
    from omase.fits import save_fit

    ase_case.tolerance = {"q_f": 1e-6}  # tighter than this fit meets (seen: 3.4e-4)
    path = save_case(ase_case, tmp_path / "ase.yaml")
    case = load_case(path)
    assert case.tolerance == {"q_f": 1e-6}
    save_fit(case, fit_case(case, auto=False))
    from omase.cli import main

    assert main(["flutter", str(path), "--no-verify", "--json"]) == 0
    assert main(["analyse", str(path)]) == 3  # q_f not within 1e-6 of the exact one: not cleared


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_gain_sets_are_within_tolerance_or_say_not(afw, seed):
    """Property test over gain sets within the design bounds (|G| <= 0.16, G2 free): for every set, either the
    state-space q_f and omega_f lie within the tolerance of the exact ones (computed here), or the verification
    says they do not."""
    rng = np.random.default_rng(seed)
    m = model_of(afw)
    sysx = FDSystem.from_case(afw)
    for _ in range(3):
        G = rng.uniform(-0.16, 0.16, size=(4, 1))
        fr = flutter(m, afw.q_max, G=G)
        v = verify(m, fr)
        ex = exact_flutter(sysx.with_gains(G), afw.q_max)
        same = (fr.q_f is None) == (ex.q_f is None)
        close = same and (
            fr.q_f is None
            or abs(fr.q_f / ex.q_f - 1) <= TOLERANCE["q_f"]
            and abs(fr.omega_f / ex.omega_f - 1) <= TOLERANCE["omega_f"]
        )
        within = close
        assert within or not v.ok, (G.ravel(), fr.q_f, ex.q_f, v.problems)
        assert v.q_f_exact == ex.q_f


def test_automatic_fit_meets_the_tolerance_at_a_design(afw):
    """A refit for one design (the loop of optimise_verified): its critical reduced frequencies are those of the exact
    solution, and the refitted model's q_f and margins agree with the exact ones at half the tolerance."""
    from omase.autofit import Condition

    G = np.array([[0.0], [-0.0626], [0.0], [-0.032]])
    cond = Condition("design", G, afw.q_max, None, afw.q_design, loops=[(1, 0), (3, 0)])
    rfa, rep = auto_fit(afw, extra=[cond], own=False)
    assert rep.met
    ex = exact_flutter(FDSystem.from_case(afw, G), afw.q_max)
    assert min(abs(k - ex.omega_f * afw.b / afw.V) for k in rep.critical_k) < 1e-9
    m = ASEModel.from_case(afw, rfa).with_(G=G)
    fr = flutter(m, afw.q_max)
    assert fr.q_f == pytest.approx(ex.q_f, rel=0.5 * TOLERANCE["q_f"])
    mr = margins(m, afw.q_design, loops=[(1, 0), (3, 0)])
    em = exact_margins(FDSystem.from_case(afw, G), afw.q_design, 3, 0)
    assert mr.loops[1].gm_pos.value == pytest.approx(em["gm_pos"][0], abs=0.5 * TOLERANCE["gm_db"])


def test_no_verify_says_so_in_the_json(tmp_path, capsys):
    import json
    import shutil

    from omase.cli import main

    for suffix in (".yaml", ".npz", ".rfa.npz"):
        shutil.copy(ROOT / "cases" / "typical_section" / f"hp1{suffix}", tmp_path / f"hp1{suffix}")
    assert main(["flutter", str(tmp_path / "hp1.yaml"), "--no-verify", "--json"]) == 0
    v = json.loads(capsys.readouterr().out)["verification"]
    assert v["ok"] is False and "--no-verify" in v["reason"] and v["q_f_exact"] is None


def test_a_broken_loop_that_cannot_be_evaluated_is_reported_not_skipped(monkeypatch, afw):
    """The verifier never drops a frequency interval silently: where the broken loop is singular at a grid point
    and beside it, the margins check says which loop, where and that it is not checked."""
    import omase.stability.frequency_domain as fd

    real, real_many = fd._broken_loop, fd._broken_loop_many

    def singular_near(sys, q, i, j, omega):
        if 100.0 < omega < 110.0:
            raise np.linalg.LinAlgError("singular")
        return real(sys, q, i, j, omega)

    def singular_near_many(sys, q, i, j, omega):  # the stacked solve fails as a whole (then point by point)
        if np.any((100.0 < omega) & (omega < 110.0)):
            raise np.linalg.LinAlgError("singular")
        return real_many(sys, q, i, j, omega)

    monkeypatch.setattr(fd, "_broken_loop", singular_near)
    monkeypatch.setattr(fd, "_broken_loop_many", singular_near_many)
    m = model_of(afw)
    v = verify(m, None, margins(m, 0.5 * afw.q_design))
    assert not v.ok
    assert any("not checked" in p and "singular at omega = 10" in p for p in v.problems), v.problems


def test_margins_alone_check_the_stability_of_the_nominal_loop_exactly():
    """Without a flutter result beside them, the margins' check sweeps the exact solution to q_d: the ASE section
    flutters at 62684.8 Pa exactly (docs/benchmarks.md) and at 62706 Pa in the state space, so at 70 kPa both are
    unstable (agreed, no margins), and at 62695 Pa the state space is stable where the exact loop is not."""
    case = load_case(ROOT / "cases" / "typical_section" / "ase.yaml")
    m = model_of(case)
    q_exact = exact_flutter(FDSystem.from_case(case), case.q_max).q_f
    q_ss = flutter(m, case.q_max).q_f
    assert q_exact < q_ss
    v = verify(m, None, margins(m, 70000.0))
    assert v.ok and v.loops[0]["ok"] and not margins(m, 70000.0).stable
    q_mid = 0.5 * (q_exact + q_ss)
    v = verify(m, None, margins(m, q_mid))
    assert not v.ok and any("stable at q_d" in p and "unstable in the exact solution" in p for p in v.problems)


def test_stability_at_q_d_counts_roots_unstable_from_the_start():
    """AFW-like G = [0.0808, 0.0738, 0.1496, 0.0894]: a rigid root unstable from the smallest q (restabilising at
    1.26 psi) and flutter at 0.0908 psi (exact), so at q_d = 1.5 psi a conjugate pair (two roots) is in the right
    half-plane in the exact solution as in the state space (net crossings below q_d: 0, plus the one from the
    start). The check must not call the exact loop stable there."""
    from omase.analysis import clearance, model_of
    from omase.case import load_case
    from omase.verification import unstable_count

    case = load_case(ROOT / "cases" / "afw_like" / "afw_like.yaml")
    m = model_of(case)
    G = np.array([[0.0808], [0.0738], [0.1496], [0.0894]])
    cl = clearance(case, m, case.q_max, case.q_design, G=G)
    v = cl.verification
    assert v.n_start == 1 and v.exact.q_f == pytest.approx(0.0908, rel=1e-3)
    assert not any("stable in the exact solution" in p for p in v.problems), v.problems
    assert unstable_count(m.pencil(), case.q_design, G) == 1  # the state space at q_d: one per conjugate pair
    assert not cl.cleared


# A free-gain AFW-like design whose roll-subsidence root and a second real root merge into a pair that crosses the
# axis a hair off the real axis (SLSQP's minimum-J design of an earlier run).
MERGED_PAIR_G = [[0.09633989930465299], [-0.023379223418381688], [-0.028421926413385347], [-0.013830922681931423]]


def test_a_merged_pair_through_the_origin_is_one_zero_frequency_instability(afw):
    """Both branches of the pair reach the axis at the same q: one crossing, the one the exact solution has (its
    origin crossing, computed on the tabulated Q), and the check agrees."""
    m = model_of(afw).with_(G=np.array(MERGED_PAIR_G))
    fr = flutter(m, afw.q_max)
    v = check_flutter(m, fr, TOLERANCE, "psi")
    ex = [c for c in v.exact.crossings if c.direction == "unstable"]
    ss = [c for c in fr.crossings if c.direction == "unstable"]
    assert len(ex) == 1 and ex[0].omega == 0.0
    assert len(ss) == 1 and ss[0].omega == 0.0
    # Seen: 3.4177528510 (state space) vs 3.4177528512 (exact), 7e-11 relative; the fit's own error is far larger.
    assert ss[0].t == pytest.approx(ex[0].q, rel=1e-6)
    assert v.ok, v.problems


def test_a_pair_below_the_tables_lowest_frequency_is_checked_as_zero_frequency(afw):
    """The same instability as another fit may give it, a pair at 0.0036 rad/s (k = 3e-6, below a tenth of the
    tables' first nonzero k = 0.02): the exact solution cannot resolve an oscillation there and sees its origin
    crossing; the check counts it as that zero-frequency instability and says so, instead of 'q_f none vs 3.42'."""
    from dataclasses import replace

    m = model_of(afw).with_(G=np.array(MERGED_PAIR_G))
    fr = flutter(m, afw.q_max)
    c = next(c for c in fr.crossings if c.direction == "unstable")
    slow = replace(c, lam=complex(c.lam.real, 0.0036))
    fr.crossings = [slow if x is c else x for x in fr.crossings]
    fr.q_f, fr.omega_f, fr.critical, fr.divergence_q, fr.divergence = c.t, 0.0036, slow, None, None
    v = check_flutter(m, fr, TOLERANCE, "psi")
    assert v.ok, v.problems
    assert any("below the tables' lowest reduced frequency" in n for n in v.notes)
    # Above the floor (k = 0.005 > 0.002) the same pair is an oscillation the exact solution would resolve: not it.
    w = 0.005 * m.V / m.b
    fast = replace(c, lam=complex(c.lam.real, w))
    fr.crossings = [fast if x is slow else x for x in fr.crossings]
    fr.omega_f, fr.critical = w, fast
    assert not check_flutter(m, fr, TOLERANCE, "psi").ok


def test_the_automatic_fit_computes_each_exact_solution_once(afw, monkeypatch):
    """The exact answer does not depend on the fit: the candidates of one automatic fit share it (exact_memo), and
    the fit chosen is the one chosen without the memo."""
    import contextlib

    import omase.autofit as autofit
    import omase.verification as verification

    design = [autofit.Condition("design", np.array(MERGED_PAIR_G), afw.q_max, None, afw.q_design)]
    calls = []
    real = verification.exact_flutter

    def counted(*args, **kwargs):
        calls.append(args[1:])
        return real(*args, **kwargs)

    monkeypatch.setattr(verification, "exact_flutter", counted)
    rfa, report = autofit.auto_fit(afw, extra=design, own=False)
    assert len(report.tried) >= 2  # the 2-lag candidate fails here, the 3-lag one holds
    assert len(calls) == 1  # one exact flutter sweep for every candidate
    monkeypatch.setattr(autofit, "exact_memo", contextlib.nullcontext)
    calls.clear()
    plain, plain_report = autofit.auto_fit(afw, extra=design, own=False)
    assert len(calls) == len(report.tried)
    assert plain_report.chosen == report.chosen
    # The same computation in the same process (seen identical); 1e-12 leaves room for a copy's summation order only.
    np.testing.assert_allclose(plain.D, rfa.D, rtol=1e-12)
    np.testing.assert_allclose(plain.E, rfa.E, rtol=1e-12)
    np.testing.assert_allclose(plain.A0, rfa.A0, rtol=1e-12)


def test_a_margin_at_the_end_of_the_searched_range_agrees_with_none_beyond_it():
    """Both solutions search gains 1/100..100 and phases +-180 deg: a margin one finds within tolerance of the end
    (20 log10(100) = 40 dB, 180 deg) and the other does not find (its crossing just beyond) is one answer; away
    from the end, or beyond the tolerance, it is a disagreement, and so is a plain difference beyond tolerance."""
    from omase.verification import margin_disagreement

    assert margin_disagreement("gm_pos", None, None, (39.8, 230.0), 0.5, "dB") is None
    assert margin_disagreement("gm_pos", 39.6, 230.0, None, 0.5, "dB") is None
    assert margin_disagreement("gm_neg", None, None, (-39.9, 10.0), 0.5, "dB") is None
    assert margin_disagreement("pm_pos", 178.5, 40.0, None, 2.0, "deg") is None
    assert "none (state space) vs 39.400 dB" in margin_disagreement("gm_pos", None, None, (39.4, 230.0), 0.5, "dB")
    assert margin_disagreement("gm_neg", None, None, (39.9, 10.0), 0.5, "dB") is not None  # the other end's sign
    assert margin_disagreement("pm_neg", None, None, (-120.0, 5.0), 2.0, "deg") is not None
    assert "+0.600 dB" in margin_disagreement("gm_pos", 10.6, 50.0, (10.0, 50.0), 0.5, "dB")
    assert margin_disagreement("gm_pos", 10.4, 50.0, (10.0, 50.0), 0.5, "dB") is None
