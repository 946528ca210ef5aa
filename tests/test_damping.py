"""KS damping constraint (omase.stability.damping): value against the exact flutter boundary, analytic
derivatives against central differences of the whole function, smoothness through a mechanism change."""

from __future__ import annotations

import numpy as np
import pytest

from omase.stability.damping import damping_ks
from omase.stability.frequency_domain import exact_flutter
from omase_test_support import ROOT


@pytest.fixture(scope="module")
def q_exact(ase_model, ase_exact):
    """Exact frequency-domain flutter dynamic pressure of the ASE section (no RFA)."""
    return exact_flutter(ase_exact, 3e5).q_f


def test_sign_changes_at_the_exact_flutter_boundary(ase_model, q_exact):
    P, G = ase_model.pencil(), ase_model.G
    below = damping_ks(P, 0.97 * q_exact, G, fm_req=0.0, n_q=30, derivatives=False)
    above = damping_ks(P, 1.03 * q_exact, G, fm_req=0.0, n_q=30, derivatives=False)
    assert below.sigma_max < 0 < above.sigma_max
    # KS bounds the largest sigma from above, by at most ln(count)/rho.
    for r in (below, above):
        count = np.count_nonzero(~np.isnan(r.sigma))
        assert r.sigma_max <= r.value <= r.sigma_max + np.log(count) / 1000.0


def test_derivatives_match_central_differences(ase_model_two_sensors):
    m = ase_model_two_sensors
    P, G, qd = m.pencil(), m.G, 40000.0
    r = damping_ks(P, qd, G, fm_req=0.44)

    def val(P=P, G=G, qd=qd):
        return damping_ks(P, qd, G, fm_req=0.44, derivatives=False).value

    for j in range(G.shape[1]):
        h = 1e-6 * abs(G[0, j])
        Gp, Gm = G.copy(), G.copy()
        Gp[0, j] += h
        Gm[0, j] -= h
        assert r.derivatives["G"][0, j] == pytest.approx((val(G=Gp) - val(G=Gm)) / (2 * h), rel=1e-5)
    h = 1e-6 * qd
    assert r.derivatives["q_design"] == pytest.approx((val(qd=qd + h) - val(qd=qd - h)) / (2 * h), rel=1e-5)
    k, l = np.unravel_index(np.argmax(np.abs(r.derivatives["F0"])), P.F0.shape)  # the most sensitive entry
    h = 1e-7 * max(abs(P.F0[k, l]), 1.0)
    dF = np.zeros_like(P.F0)
    dF[k, l] = h
    fd = (val(P=P.with_arrays(F0=P.F0 + dF)) - val(P=P.with_arrays(F0=P.F0 - dF))) / (2 * h)
    assert r.derivatives["F0"][k, l] == pytest.approx(fd, rel=1e-5)


def test_smooth_where_q_f_has_a_kink():
    """AFW-like wing, G4 through the change of flutter mechanism (G2 from the roll requirement): q_f has a kink
    there (its one-sided slopes have opposite signs), the KS damping is differentiable there (its analytic slope
    is the limit of central differences from both sides)."""
    from omase.analysis import model_of
    from omase.case import load_case
    from omase.stability.flutter import flutter
    from omase.static_aeroelastic import control_effectiveness

    case = load_case(ROOT / "cases" / "afw_like" / "afw_like.yaml")
    m = model_of(case)
    r = np.zeros(case.n)
    r[0] = 1.0 / case.sensors[0].modal[0]
    L = control_effectiveness(m.Ks, m.rfa.A0, case.q_design, r, [0]).elastic[list(m.surface_of)]
    L_req = float(case.G[:, 0] @ L)

    def gains(g4):
        G = np.zeros_like(case.G)
        G[3, 0], G[1, 0] = g4, (L_req - g4 * L[3]) / L[1]
        return G

    def ks_slope(g4):  # d KS / d G4 along the roll requirement (Eq. 41)
        d = damping_ks(m.pencil(), case.q_design, gains(g4)).derivatives["G"][:, 0]
        return d[3] - L[3] / L[1] * d[1]

    def qf(g4):
        return flutter(m, case.q_max, G=gains(g4)).q_f

    # The kink: where q_f peaks along G4 (the change of flutter mechanism of the flutter-only path).
    g4 = np.linspace(-0.024, -0.018, 61)
    peak = g4[int(np.argmax([qf(g) for g in g4]))]
    a, b, h = peak + 4e-4, peak - 4e-4, 5e-5  # either side of it
    s_a, s_b = (qf(a + h) - qf(a - h)) / (2 * h), (qf(b + h) - qf(b - h)) / (2 * h)
    assert s_a < 0 < s_b  # q_f rises as G4 goes negative, then falls: a kink between

    def ks(g4):
        return damping_ks(m.pencil(), case.q_design, gains(g4), derivatives=False).value

    hk = 1e-6
    fd = (ks(peak + hk) - ks(peak - hk)) / (2 * hk)
    # Central differences of a smooth function: error O(h^2), round-off ~1e-12/h; seen 2e-7 relative.
    assert ks_slope(peak) == pytest.approx(fd, rel=1e-5)


def test_reversal_pressure_against_the_steady_eigenproblem():
    """The control-reversal q of each AFW-like surface against an independent route: the moment vanishes with the
    elastic equilibrium where det([[Ks_ee + q As0_ee, q Ac0_e], [a^T, r Ac0]]) = 0, the real positive generalized
    eigenvalues of the steady tables (scipy's QZ), for the trailing-edge surfaces (the leading edges do not
    reverse below q_max)."""
    import scipy.linalg as sla

    from omase.analysis import model_of
    from omase.case import load_case
    from omase.static_aeroelastic import reversal_q
    from omase_test_support import ROOT, load_script

    gen = load_script(ROOT / "cases" / "afw_like" / "generate.py", "afw_like_generate")
    case = load_case(ROOT / "cases" / "afw_like" / "afw_like.yaml")
    m = model_of(case)
    spec = gen.roll_spec(case)
    r, rigid = np.array(spec["r"]), spec["rigid"]
    got = reversal_q(m.Ks, m.rfa.A0, r, rigid, case.q_max)
    n = m.n
    As0, Ac0 = m.rfa.A0[:, :n], m.rfa.A0[:, n:]
    e = [i for i in range(n) if i not in rigid]
    for j, q_r in enumerate(got):
        K = np.zeros((len(e) + 1, len(e) + 1))
        A = np.zeros_like(K)
        K[: len(e), : len(e)] = m.Ks[np.ix_(e, e)]
        A[: len(e), : len(e)] = As0[np.ix_(e, e)]
        A[: len(e), -1] = Ac0[e, j]
        K[-1, : len(e)] = r @ As0[:, e]
        K[-1, -1] = r @ Ac0[:, j]
        q = sla.eigvals(K, -A)
        q = np.sort(q[np.isfinite(q) & (np.abs(q.imag) < 1e-9 * np.abs(q)) & (q.real > 0)].real)
        q = q[q <= case.q_max]
        if q_r is None:
            assert q.size == 0
        else:
            assert q_r == pytest.approx(q[0], rel=1e-9)  # both to round-off of the steady tables
    assert got[1] is not None and got[3] is not None  # TE_in, TE_out reverse below q_d (1 + 0.44) = 2.16 psi
    assert max(got[1], got[3]) < 1.44 * case.q_design
