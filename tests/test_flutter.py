"""Flutter (Eq. 10, 16): benchmarks, exact frequency-domain agreement, tracking edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from omase.aero.theodorsen import section_gaf
from omase.stability.eigen import EIG_COUNT, eig_lr
from omase.stability.flutter import flutter, matched_flutter
from omase.stability.frequency_domain import GAF, FDSystem, exact_flutter, exact_matched
from omase_test_support import HP1_FREQ_RATIO, HP1_SPEED_RATIO, KARPEL_U_F, KARPEL_W_F, model_of_case

RHO = 1.225


def test_hp1_matched_point_within_0p1_percent(generator):
    """docs/benchmarks.md section 1: U_F/(b w_theta) = 2.1839, w_F/w_theta = 0.6490 (exact Theodorsen).
    Seen with the automatic fit: +0.005 % and -0.010 %; the limit 0.1 % is three times Karpel's below."""
    case = generator.hp1()
    res = matched_flutter(model_of_case(case), RHO, case.q_max)
    w_theta = 100.0
    assert res.V_f / (case.b * w_theta) == pytest.approx(HP1_SPEED_RATIO, rel=1e-3)
    assert res.omega_f / w_theta == pytest.approx(HP1_FREQ_RATIO, rel=1e-3)
    assert res.q_f == pytest.approx(0.5 * RHO * res.V_f**2, rel=1e-9)


def test_karpel_three_dof_matched_point_within_0p1_percent(generator):
    """docs/benchmarks.md section 2: U_F = 301.67 m/s, w_F = 70.57 rad/s. Seen: -0.009 % and -0.033 %."""
    case = generator.karpel3()
    res = matched_flutter(model_of_case(case), RHO, case.q_max)
    assert res.V_f == pytest.approx(KARPEL_U_F, rel=1e-3)
    assert res.omega_f == pytest.approx(KARPEL_W_F, rel=1e-3)


def test_frequency_domain_reference_reproduces_the_benchmarks(generator):
    """The verifier itself, on exact Theodorsen aerodynamics: HP-1 U_F/(b w_theta) = 2.1839, w_F/w_theta = 0.6490
    (docs/benchmarks.md section 1) and Karpel's section U_F = 301.67 m/s, w_F = 70.57 rad/s (section 2), to the
    digits given; at fixed V = U_F its flutter q is rho U_F^2 / 2 (the two exact formulations agree)."""
    hp = generator.hp1()
    sys_hp = FDSystem(
        hp.Ms,
        hp.Ks,
        hp.Bs,
        hp.Mc,
        GAF(fun=lambda k: section_gaf([k], 1.0, -0.2)[0], k_max=2.0),
        1.0,
        hp.V,
        [],
        [],
        [],
        [],
    )
    ex = exact_matched(sys_hp, RHO, hp.q_max)
    assert ex.V_f / 100.0 == pytest.approx(HP1_SPEED_RATIO, abs=5e-5) and ex.omega_f / 100.0 == pytest.approx(
        HP1_FREQ_RATIO, abs=5e-5
    )
    case = generator.karpel3()
    p = generator.KARPEL
    gaf = GAF(fun=lambda k: section_gaf([k], p["b"], p["a"], p["c"])[0], k_max=2.0)
    sysfd = FDSystem(case.Ms, case.Ks, case.Bs, case.Mc, gaf, case.b, KARPEL_U_F, [], [], [], np.zeros((0, 0)))
    ex = exact_matched(sysfd, RHO, case.q_max)
    assert ex.V_f == pytest.approx(KARPEL_U_F, abs=0.005) and ex.omega_f == pytest.approx(KARPEL_W_F, abs=0.005)
    fixed = exact_flutter(sysfd, 1e5)
    assert fixed.q_f == pytest.approx(0.5 * RHO * KARPEL_U_F**2, rel=5e-5)
    assert fixed.omega_f == pytest.approx(KARPEL_W_F, abs=0.005)


def test_ase_closed_loop_flutter_matches_exact_frequency_domain(ase_model, ase_exact):
    """Every crossing of the closed loop agrees with det Z(i omega, q) = 0: seen 0.09 % in q and 0.02 % in
    omega (the second crossing), limits 0.2 % and 0.05 %."""
    res = flutter(ase_model, 3e5)
    exact = exact_flutter(ase_exact, 3e5).crossings
    assert len(res.crossings) == len(exact) >= 1
    for c, e in zip(res.crossings, exact):
        assert c.t == pytest.approx(e.q, rel=2e-3)
        assert c.omega == pytest.approx(e.omega, rel=5e-4)
        assert c.direction == e.direction
    assert res.q_f == pytest.approx(exact[0].q, rel=2e-3)
    assert res.crossings[0].direction == "unstable"


def test_newton_refinement_converges_tightly_in_few_eigen_solutions(ase_model):
    res = flutter(ase_model, 3e5)
    c = res.critical
    assert c.n_eig <= 8
    # At q_f a root sits on the imaginary axis to round-off: |Re| tiny against |lambda|.
    lam, _, _ = eig_lr(*res.pencil.closed(res.q_f))
    nearest = lam[np.argmin(np.abs(lam - c.lam))]
    assert abs(nearest.real) < 1e-9 * abs(nearest)
    # Newton with Eq. 16 converges quadratically: one more step changes q_f by ~ nothing.
    assert abs(c.lam.real / c.dlam.real) < 1e-10 * res.q_f


@pytest.mark.parametrize("n_q", [4, 7, 61])
def test_hump_mode_between_sweep_points_is_caught(ase_model, ase_exact, n_q):
    """With G = 0.04 the pitch root goes unstable and stable again (a hump): found even when the
    grid has only a few points, and in agreement with the exact frequency-domain boundary (seen: 0.05 %, 0.06 %
    and, for the third crossing at 6x the first q, 0.27 %; limit 0.4 %)."""
    G = np.array([[0.04]])
    res = flutter(ase_model, 3e5, G=G, n_q=n_q)
    exact = exact_flutter(ase_exact.with_gains(G), 3e5).crossings
    assert [c.direction for c in res.crossings] == ["unstable", "stable", "unstable"]
    assert [e.direction for e in exact] == ["unstable", "stable", "unstable"]
    for c, e in zip(res.crossings, exact):
        assert c.t == pytest.approx(e.q, rel=4e-3)


def test_divergence_reported_as_such(generator):
    """HP-1 at fixed V: pitch divergence at q_D = K_alpha / (4 pi (a + 1/2) b^2) (steady Theodorsen
    moment about the elastic axis), reported with omega = 0 and not as flutter."""
    case = generator.hp1()
    res = flutter(model_of_case(case), case.q_max)
    a = -0.2
    q_div = case.Ks[1, 1] / (4 * np.pi * (a + 0.5) * case.b**2)
    assert res.divergence_q == pytest.approx(q_div, rel=1e-9)
    div = [c for c in res.crossings if c.omega == 0.0]
    assert len(div) == 1 and div[0].direction == "unstable"
    assert res.q_f < res.divergence_q and res.omega_f > 0


def test_rigid_body_mode_is_neutral_not_flutter(generator):
    """HP-1 with free plunge: a root stays at the origin for every q; it must not be a crossing,
    and the flutter point still matches the exact frequency-domain answer."""
    case = generator.hp1()
    case.Ks = case.Ks.copy()
    case.Ks[0, 0] = 0.0
    res = flutter(model_of_case(case), case.q_max)
    assert res.sweep.neutral.sum() >= 1
    gaf = GAF(fun=lambda k: section_gaf([k], case.b, -0.2)[0], k_max=1.5)
    sysfd = FDSystem(case.Ms, case.Ks, case.Bs, case.Mc, gaf, case.b, case.V, [], [], [], np.zeros((0, 0)))
    exact = exact_flutter(sysfd, case.q_max)
    assert res.q_f == pytest.approx(exact.q_f, rel=3e-3)  # seen 0.13 %
    # The rigid root gives no crossing: the crossings are the exact ones, one flutter point.
    assert [c.direction for c in res.crossings] == [e.direction for e in exact.crossings] == ["unstable"]


def test_no_flutter_below_q_max_is_an_answer(generator):
    case = generator.hp1()
    res = flutter(model_of_case(case), 20000.0)
    js = res.to_json()
    assert js["q_f"] is None and js["omega_f"] is None and js["k_f"] is None and js["crossings"] == []


def test_eigen_solutions_counted(ase_model):
    n0 = EIG_COUNT.n
    flutter(ase_model, 3e5)
    assert EIG_COUNT.n > n0


def test_split_flap_case_reproduces_the_single_flap_case(generator):
    """ase2 (two half-flaps, inner gain doubled, outer zero) is the same closed loop as ase."""
    a = flutter(model_of_case(generator.ase()), 1.5e5)
    b = flutter(model_of_case(generator.ase2()), 1.5e5)
    assert b.q_f == pytest.approx(a.q_f, rel=1e-9) and b.omega_f == pytest.approx(a.omega_f, rel=1e-9)


def test_loop_unstable_without_airflow_is_reported_not_flutter(ase_model, ase_exact):
    """G = -0.1 destabilises the pitch root already at the smallest q: no flutter crossing, so no q_f from the core
    (the root is reported), and the one crossing is the exact restabilising one. The OpenMDAO component reports
    q_f = 0 and FM = -1 - sigma from that root's damping indicator (computed here from the closed-loop roots)."""
    import openmdao.api as om

    from omase.om import FlutterComp
    from omase.om.statespace import pencil_values
    from omase.stability.damping import reference_frequency

    G = np.array([[-0.1]])
    res = flutter(ase_model, 3e5, G=G)
    assert res.unstable_at_start and res.q_f is None
    exact = exact_flutter(ase_exact.with_gains(G), 3e5).crossings
    assert [c.direction for c in res.crossings] == [e.direction for e in exact] == ["stable"]
    assert res.crossings[0].t == pytest.approx(exact[0].q, rel=1e-4)  # seen 3e-5
    lam = eig_lr(*ase_model.pencil().closed(res.sweep.t[0], G))[0]
    w = reference_frequency(ase_model.Ms, ase_model.Ks)
    sigma = (lam.real / np.sqrt(np.abs(lam) ** 2 + w**2)).max()
    assert sigma > 0
    p = om.Problem(reports=None)
    p.model.add_subsystem("f", FlutterComp(model=ase_model, q_max=3e5), promotes=["*"])
    p.setup()
    for k, v in pencil_values(ase_model).items():
        p.set_val(k, v)
    p.set_val("G", G)
    p.set_val("q_design", 4e4)
    p.run_model()
    assert p.get_val("q_f")[0] == 0.0
    assert p.get_val("FM")[0] == pytest.approx(-1.0 - sigma, rel=1e-12)


def test_sweep_is_consistent_when_refinement_rounds_run_out(ase_model):
    """With no refinement rounds left the sweep still returns one tracked row per t (regression)."""
    from omase.stability.eigen import sweep
    from omase.stability.flutter import QFamily

    sw = sweep(QFamily(ase_model.pencil(), np.array([[0.04]])), np.linspace(300.0, 3e5, 4), max_rounds=0)
    assert sw.lam.shape[0] == sw.t.size == len(sw.points)


class _OriginCrossing:
    """A real family with a neutral root at the origin for every t (a rigid-body displacement) and a real root
    crossing it at ``t_star`` with slope ``a``, in a random non-orthogonal basis: where the two meet they are a
    semi-simple double root, and the computed eigenvectors there are any mix of the two."""

    real = True

    def __init__(self, S: np.ndarray, a: float, t_star: float, rest: list[float]):
        self.S, self.Si, self.a, self.t_star, self.rest = S, np.linalg.inv(S), a, t_star, rest

    def matrices(self, t):
        D = np.diag([0.0, self.a * (t - self.t_star), *self.rest])
        return self.S @ D @ self.Si, np.eye(D.shape[0])

    def dmatrices(self, t):
        D = np.diag([0.0, self.a, *[0.0] * len(self.rest)])
        return self.S @ D @ self.Si, np.zeros((D.shape[0],) * 2)


def test_real_crossing_beside_a_neutral_root_at_the_origin_is_refined_to_the_crossing():
    """A divergence beside a rigid-body root: the refinement picked a root per iterate by value and eigenvector
    and, at the double root, followed the neutral one to the end of its bracket (every one of these 100 families:
    a crossing reported up to 0.1 away with dlambda/dt = 0). The exact crossing is t_star, slope a."""
    from omase.stability.eigen import find_crossings, sweep

    rng = np.random.default_rng(0)
    for _ in range(100):
        fam = _OriginCrossing(
            np.eye(6) + 0.5 * rng.standard_normal((6, 6)), 40.0, rng.uniform(1.2, 1.8), [-30.0, -45.0, -60.0, -80.0]
        )
        crossings = [c for c in find_crossings(fam, sweep(fam, np.linspace(0.0, 3.0, 31))) if c.direction == "unstable"]
        assert len(crossings) == 1
        c = crossings[0]
        # rtol 1e-10 of the refinement; the slope from the branch's own vectors (not a mix with the neutral root's)
        assert c.t == pytest.approx(fam.t_star, rel=1e-9) and c.dlam == pytest.approx(40.0, rel=1e-9)


class _FromTheOrigin:
    """A real root at the origin at the start (5e-10: a rigid-body displacement, to round-off) that moves into the
    left half-plane as t grows, beside stable roots, in a random basis."""

    real = True

    def __init__(self, S: np.ndarray):
        self.S, self.Si = S, np.linalg.inv(S)

    def matrices(self, t):
        return self.S @ np.diag([5e-10 - 10.0 * t, -30.0, -45.0, -60.0]) @ self.Si, np.eye(4)

    def dmatrices(self, t):
        return self.S @ np.diag([-10.0, 0.0, 0.0, 0.0]) @ self.Si, np.zeros((4, 4))


def test_a_root_at_the_origin_at_the_start_is_not_unstable_there():
    """A root at the origin to round-off at the first sweep point has no sign: counted unstable at the start it made
    a design "never cleared" (the AFW-like roll angle, whose branch swapped with the roll-subsidence root where that
    crosses the origin, so that the branch was not neutral over the sweep; envelope study, Mach 0.8 design at Mach
    0.7). No root here is ever in the right half-plane."""
    from omase.stability.eigen import sweep

    rng = np.random.default_rng(1)
    for _ in range(20):
        fam = _FromTheOrigin(np.eye(4) + 0.3 * rng.standard_normal((4, 4)))
        assert sweep(fam, np.linspace(0.0, 3.0, 31)).unstable_at_start == []


class _BranchPoint:
    """Two roots ``c +- sqrt(k (t - t0))`` (``sign`` +1: a complex pair that meets on the real axis at ``t0`` and
    splits into two real roots; -1: two real roots that merge there into a pair), beside stable roots, in a random
    non-orthogonal basis: a square-root branch point, where the roots' first-order prediction fails at every step."""

    real = True

    def __init__(self, S: np.ndarray, c: float, k: float, t0: float, sign: float):
        self.S, self.Si, self.c, self.k, self.t0, self.sign = S, np.linalg.inv(S), c, k, t0, sign

    def _block(self, t, d=False):
        B = np.zeros((5, 5))
        if d:
            B[1, 0] = self.sign * self.k
        else:
            B[:2, :2] = [[self.c, 1.0], [self.sign * self.k * (t - self.t0), self.c]]
            B[2:, 2:] = np.diag([-200.0, -300.0, -400.0])  # clear of the pair's path
        return B

    def matrices(self, t):
        return self.S @ self._block(t) @ self.Si, np.eye(5)

    def dmatrices(self, t):
        return self.S @ self._block(t, d=True) @ self.Si, np.zeros((5, 5))

    def pair(self, t):
        """The pair's two roots at t (the upper or right one first)."""
        r = np.sqrt(complex(self.sign * self.k * (t - self.t0)))
        return self.c + r, self.c - r


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_split_on_the_real_axis_far_from_the_axis_is_not_halved_and_follows_one_convention(sign):
    """A split (or merger) on the real axis well left of the imaginary axis: no step size resolves the match there,
    so the sweep does not halve it (it halved down to its smallest step: 13-14 more eigen-solutions per split), and
    the pair's upper root continues the right real root, whatever round-off says (both are equally close). The
    roots at every sweep point are the analytic ones."""
    from omase.stability.eigen import sweep

    rng = np.random.default_rng(2)
    for _ in range(10):
        fam = _BranchPoint(np.eye(5) + 0.3 * rng.standard_normal((5, 5)), -50.0, 400.0, rng.uniform(1.1, 1.9), sign)
        grid = np.linspace(0.0, 3.0, 31)
        n0 = EIG_COUNT.n
        sw = sweep(fam, grid)
        assert sw.t.size == grid.size and EIG_COUNT.n - n0 == grid.size
        branch = int(np.argmin(np.abs(sw.lam[0] - fam.pair(0.0)[0])))  # the upper (or right) root's branch
        lam, exact = sw.lam[:, branch], np.array([fam.pair(t)[0] for t in sw.t])
        # 1e-10: eigenvalues of a matrix in a basis of condition ~10 (round-off ~1e-13 of |lambda| = 60)
        np.testing.assert_allclose(lam, exact, rtol=1e-10, atol=1e-10)
        assert sw.crossings == [] and sw.unstable_at_start == []


def test_a_real_root_split_near_the_axis_is_halved_and_its_crossing_found():
    """A split just left of the axis (c = -0.5), after which the right real root crosses zero at t0 + c^2 / k: the
    interval is not clean, so it is halved as before, and the divergence is refined to the analytic point."""
    from omase.stability.eigen import find_crossings, sweep

    rng = np.random.default_rng(3)
    for _ in range(10):
        t0 = rng.uniform(1.1, 1.9)
        fam = _BranchPoint(np.eye(5) + 0.3 * rng.standard_normal((5, 5)), -0.5, 40.0, t0, 1.0)
        crossings = [c for c in find_crossings(fam, sweep(fam, np.linspace(0.0, 3.0, 31))) if c.direction == "unstable"]
        assert len(crossings) == 1 and crossings[0].lam.imag == 0.0
        assert crossings[0].t == pytest.approx(t0 + 0.25 / 40.0, rel=1e-9)  # the refinement's rtol 1e-10
