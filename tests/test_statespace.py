"""State-space assembly (Eq. 4-9) checked against the frequency-domain equation it represents."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from omase.case import Sensor


def _Qtilde(rfa, sbar):
    """Eq. 2 at a complex s_bar (the definition, written out)."""
    return (
        rfa.A0
        + rfa.A1 * sbar
        + rfa.A2 * sbar**2
        + rfa.D @ np.linalg.solve(sbar * np.eye(rfa.R.size) - np.diag(rfa.R), rfa.E) * sbar
    )


def test_pencil_represents_equation_1_with_the_rfa(ase_model):
    """For any s, x = {xi, s xi, x_a(s), actuator states} makes the xi_ddot rows of (sE - F) x equal
    to (Ms s^2 + Bs s + Ks + q Q~s) xi + (Mc s^2 + q Q~c) delta (Eq. 1 with Eq. 2)."""
    m = ase_model.with_(Bs=np.array([[3.0, 0.5], [0.5, 7.0]]))
    P = m.pencil()
    rng = np.random.default_rng(0)
    q = 31000.0
    for s in (0.3 + 40j, -2.0 + 150j, 5.0 - 20j):
        xi = rng.normal(size=2) + 1j * rng.normal(size=2)
        delta = rng.normal() + 1j * rng.normal()
        sbar = s * m.b / m.V
        u = np.concatenate([xi, [delta]])
        xa = np.linalg.solve(sbar * np.eye(m.rfa.n_states) - np.diag(m.rfa.R), m.rfa.E @ u) * sbar
        x = np.concatenate([xi, s * xi, xa, [delta, s * delta, s * s * delta]])
        F, E = P.closed(q, np.zeros_like(m.G))
        r = (s * E - F) @ x
        Qt = _Qtilde(m.rfa, sbar)
        want = (m.Ms * s * s + m.Bs * s + m.Ks + q * Qt[:, :2]) @ xi + (m.Mc[:, 0] * s * s + q * Qt[:, 2]) * delta
        assert np.allclose(r[P.xd], want, rtol=1e-12, atol=1e-9 * np.abs(want).max())
        assert np.allclose(r[P.xa], 0, atol=1e-9 * np.abs(xa).max())  # aerodynamic state equations hold


def test_actuator_transfer_function(ase_model):
    """delta/u = a w^2 / ((s + a)(s^2 + 2 zeta w s + w^2)) (Eq. 6)."""
    P = ase_model.pencil()
    act = ase_model.actuators[0]
    rows = P.actuator_rows(0)
    Aac = P.F0[rows, rows]
    Bac = P.B[rows, 0]
    for s in (1j * 50.0, 2.0 + 300j, 10.0):
        tf = np.linalg.solve(s * np.eye(3) - Aac, Bac)[0]
        want = act.a * act.omega**2 / ((s + act.a) * (s * s + 2 * act.zeta * act.omega * s + act.omega**2))
        assert abs(tf - want) < 1e-12 * abs(want)


def test_closed_loop_pencil_equals_explicit_A_bar_with_rate_and_acceleration_sensors(ase_model):
    """Eq. 9 with Eq. 8: A_bar = A + B G (Cv + Phi^T-row A) for acceleration sensors."""
    m = ase_model.with_(
        sensors=ase_model.sensors + [Sensor("plunge_acc", "acceleration", np.array([1.0, 0.2]))],
        G=np.array([[0.03, 0.0004]]),
    )
    P = m.pencil()
    q = 25000.0
    F0, E0 = P.closed(q, np.zeros_like(m.G))
    A = np.linalg.solve(E0, F0)  # open loop A of Eq. 7
    C = P.Cv + P.Ca @ A  # Eq. 8a and 8b
    A_bar = A + P.B @ m.G @ C
    lam_ref = sla.eigvals(A_bar)
    lam = sla.eigvals(*P.closed(q))
    # Same spectrum: every root has a partner (two floating-point paths, so 1e-8 of the spectral radius).
    gap = np.abs(lam[:, None] - lam_ref[None, :]).min(axis=1)
    assert gap.max() < 1e-8 * np.abs(lam_ref).max()
    assert np.allclose(P.A_bar(q), A_bar, rtol=1e-10, atol=1e-10 * np.abs(A_bar).max())


def test_state_count_matches_the_paper_layout(ase_model):
    P = ase_model.pencil()
    n, nL, na = 2, ase_model.rfa.n_states, 1
    assert P.N == 2 * n + nL + 3 * na
    # Only the xi_ddot rows depend on q (Eq. 20-23).
    rows = np.flatnonzero(np.any(P.F1 != 0, axis=1) | np.any(P.E1 != 0, axis=1))
    assert set(rows) <= set(range(P.xd.start, P.xd.stop))


@pytest.mark.parametrize("filtered", [False, True], ids=["static law", "filtered loops"])
def test_pencil_partials_chained_with_pencil_eigen_derivatives_equal_eigen_derivatives(ase_model, filtered):
    """The OpenMDAO route (d pencil / d input, then d lambda / d pencil) is Eq. 15 with Eq. 24-30; with filters on
    both loops (a rate and an acceleration sensor) also for the sensor rows through the filters and every filter
    parameter."""
    from omase.control_law import Block, ControlLaw, Loop
    from omase.stability.flutter import flutter
    from omase.statespace import PENCIL_ARRAYS, eigen_derivatives, pencil_eigen_derivatives, pencil_partials

    m = ase_model.with_(
        sensors=ase_model.sensors + [Sensor("plunge_acc", "acceleration", np.array([1.0, 0.3]))],
        G=np.array([[0.03, 0.0002]]),
    )
    if filtered:
        m = m.with_(
            law=ControlLaw(
                [
                    Loop(0, 0, [Block("lowpass2", {"omega": 600.0, "zeta": 0.7})]),
                    Loop(
                        0,
                        1,
                        [Block("washout", {"omega": 3.0}), Block("leadlag", {"omega_zero": 20.0, "omega_pole": 60.0})],
                    ),
                ]
            )
        )
    res = flutter(m, 3e5)
    c = res.critical
    direct = eigen_derivatives(res.pencil, res.q_f, res.G, c.lam, c.x, c.y)
    dp = pencil_eigen_derivatives(res.pencil, res.q_f, res.G, c.lam, c.x, c.y)
    parts = pencil_partials(m)
    sizes = {
        "Ms": 4,
        "Ks": 4,
        "Bs": 4,
        "Mc": 2,
        "actuator_a": 1,
        "actuator_omega": 1,
        "actuator_zeta": 1,
        "sensor_c": 4,
    } | ({"law": 5} if filtered else {})
    chained = {k: np.zeros(v, complex) for k, v in sizes.items()}
    for (arr, inp), (rows, cols, vals) in parts.items():
        assert arr in PENCIL_ARRAYS
        np.add.at(chained[inp], cols, dp[arr].ravel()[rows] * vals)
    want = {
        "Ms": direct.Ms,
        "Ks": direct.Ks,
        "Bs": direct.Bs,
        "Mc": direct.Mc,
        "actuator_a": direct.a,
        "actuator_omega": direct.omega,
        "actuator_zeta": direct.zeta,
        "sensor_c": direct.sensor,
    } | ({"law": direct.law} if filtered else {})
    for k, v in want.items():
        assert np.allclose(chained[k], v.ravel(), rtol=1e-10, atol=1e-14 * np.abs(v).max()), k
    assert np.allclose(dp["G"], direct.G) and np.isclose(dp["q"], direct.q)
