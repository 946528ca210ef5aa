"""Generate the typical-section cases (omase-case/1) from exact Theodorsen aerodynamics.

    python cases/typical_section/generate.py        # writes hp1, karpel3 and ase (.yaml + .npz)

(a) ``hp1``: Hodges & Pierce HP-1, 2 DOF (plunge h/b, pitch), open loop (docs/benchmarks.md section 1).
(b) ``karpel3``: Karpel's 3-DOF section, the flap a third, spring-restrained structural mode
    (docs/benchmarks.md section 2).
The minimum-state fits are the automatic ones (omase.autofit): verified against the exact solution
of the tabulated Theodorsen aerodynamics at every analysis condition of the case.
Each case is written with its stored RFA fit (``<name>.rfa.npz``), so analyses never refit.

(c) ``ase``: the same section with the flap driven by a third-order actuator instead of a spring,
    a pitch-rate sensor and one gain; q_design below the closed-loop flutter point.
(d) ``ase2``: (c) with the flap split into two halves on separate actuators, for design studies
    (a dependent gain meets a lift requirement while the other is designed).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from omase.aero.theodorsen import section_gaf
from omase.case import Actuator, Case, Sensor, load_case, save_case
from omase.fits import fit_case, save_fit

HERE = Path(__file__).resolve().parent
RHO = 1.225
# Tabulated reduced frequencies: dense where these sections flutter (k ~ 0.2-0.3).
K_TABLE = np.array([0.0, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0])

# Karpel's section (docs/benchmarks.md section 2).
KARPEL = dict(
    b=1.0, a=-0.4, c=0.6, mu=40.0, x_th=0.2, x_b=-0.025, r_th2=0.25, r_b2=0.00625, w_h=50.0, w_th=100.0, w_b=300.0
)
# The ASE section's actuator, sensor and control law.
ASE_ACTUATOR = dict(a=300.0, omega=400.0, zeta=0.7)
ASE_GAIN = 0.03  # rad flap per rad/s pitch rate: flap down for nose-up rate adds pitch damping
ASE_Q_DESIGN = 40000.0


def hp1() -> Case:
    """HP-1: a = -1/5, x_theta = 0.1, mu = 20, r^2 = 6/25, w_h/w_theta = 2/5, b = 1 m, w_theta = 100 rad/s."""
    b, a, x_th, mu, r2, sigma, w_th = 1.0, -0.2, 0.1, 20.0, 6.0 / 25.0, 0.4, 100.0
    m = mu * np.pi * RHO * b * b
    Ms = m * b * b * np.array([[1.0, x_th], [x_th, r2]])
    Ks = m * b * b * np.diag([(sigma * w_th) ** 2, r2 * w_th**2])
    Q = section_gaf(K_TABLE, b, a)
    return Case(
        name="HP-1 typical section (2 DOF, open loop)",
        units="SI",
        b=b,
        V=200.0,
        Ms=Ms,
        Ks=Ks,
        Bs=np.zeros((2, 2)),
        Mc=np.zeros((2, 0)),
        k=K_TABLE.copy(),
        Qs=Q,
        Qc=np.zeros((K_TABLE.size, 2, 0), complex),
        modes=["plunge", "pitch"],
        rfa={"method": "minimum-state", "auto": True},
        q_max=60000.0,
        density=RHO,
    )


def _karpel_matrices():
    p = KARPEL
    b, a, c = p["b"], p["a"], p["c"]
    m = p["mu"] * np.pi * RHO * b * b
    x_th, x_b, r_th2, r_b2 = p["x_th"], p["x_b"], p["r_th2"], p["r_b2"]
    Ms = (
        m
        * b
        * b
        * np.array(
            [
                [1.0, x_th, x_b],
                [x_th, r_th2, r_b2 + x_b * (c - a)],
                [x_b, r_b2 + x_b * (c - a), r_b2],
            ]
        )
    )
    Ks = m * b * b * np.diag([p["w_h"] ** 2, r_th2 * p["w_th"] ** 2, r_b2 * p["w_b"] ** 2])
    Q = section_gaf(K_TABLE, b, a, c)
    return Ms, Ks, Q


def karpel3() -> Case:
    """Karpel's 3-DOF section, flap on a hinge spring (w_beta = 300 rad/s)."""
    Ms, Ks, Q = _karpel_matrices()
    return Case(
        name="Karpel 3-DOF typical section (flap on a hinge spring)",
        units="SI",
        b=KARPEL["b"],
        V=300.0,
        Ms=Ms,
        Ks=Ks,
        Bs=np.zeros((3, 3)),
        Mc=np.zeros((3, 0)),
        k=K_TABLE.copy(),
        Qs=Q,
        Qc=np.zeros((K_TABLE.size, 3, 0), complex),
        modes=["plunge", "pitch", "flap"],
        rfa={"method": "minimum-state", "auto": True},
        q_max=100000.0,
        density=RHO,
    )


def ase(gain: float = ASE_GAIN, q_design: float = ASE_Q_DESIGN) -> Case:
    """Karpel's section with the flap driven by an actuator: 2 structural modes, 1 control mode."""
    Ms3, Ks3, Q3 = _karpel_matrices()
    return Case(
        name="ASE typical section (flap actuator, pitch-rate feedback)",
        units="SI",
        b=KARPEL["b"],
        V=300.0,
        Ms=Ms3[:2, :2].copy(),
        Ks=Ks3[:2, :2].copy(),
        Bs=np.zeros((2, 2)),
        Mc=Ms3[:2, 2:].copy(),
        k=K_TABLE.copy(),
        Qs=Q3[:, :2, :2].copy(),
        Qc=Q3[:, :2, 2:].copy(),
        modes=["plunge", "pitch"],
        rfa={"method": "minimum-state", "auto": True},
        surfaces=["flap"],
        actuators=[Actuator("flap", **ASE_ACTUATOR)],
        sensors=[Sensor("pitch_rate", "rate", np.array([0.0, 1.0]))],
        G=np.array([[gain]]),
        q_design=q_design,
        q_max=150000.0,
    )


def ase2(g_in: float = 2 * ASE_GAIN, g_out: float = 0.0, q_design: float = ASE_Q_DESIGN) -> Case:
    """The ASE section with its flap split into two halves on separate actuators (for design studies).

    Each half carries half of the flap's aerodynamic and inertial coupling; the inner half keeps
    the ASE actuator, the outer half has a slower one. With ``g_in = 0.06`` and ``g_out = 0`` the
    closed loop is the ``ase`` case's.
    """
    c = ase(q_design=q_design)
    c.name = "ASE typical section, flap split in two halves on separate actuators"
    c.surfaces = ["flap_in", "flap_out"]
    c.Mc = np.hstack([c.Mc, c.Mc]) / 2
    c.Qc = np.concatenate([c.Qc, c.Qc], axis=2) / 2
    c.actuators = [Actuator("flap_in", **ASE_ACTUATOR), Actuator("flap_out", a=200.0, omega=300.0, zeta=0.6)]
    c.G = np.array([[g_in], [g_out]])
    return c


# The filtered ASE section's roll-off: a second-order low-pass at 600 rad/s (an anti-aliasing or sensor filter).
ROLL_OFF = {"omega": 600.0, "zeta": 0.7}


def ase_filtered(q_design: float = ASE_Q_DESIGN) -> Case:
    """The ASE section with a dynamic control law: the pitch-rate loop through a second-order roll-off,
    ``K(s) = G omega^2/(s^2 + 2 zeta omega s + omega^2)`` (omase.control_law)."""
    from omase.control_law import Block, ControlLaw, Loop

    c = ase(q_design=q_design)
    c.name = "ASE typical section, pitch-rate loop through a second-order roll-off"
    c.law = ControlLaw([Loop(0, 0, [Block("lowpass2", dict(ROLL_OFF))])])
    return c


def ase_matrix(g_in: float = 0.045, g_out: float = 0.015, q_design: float = ASE_Q_DESIGN) -> Case:
    """The split-flap ASE section (``ase2``) with a control law given as matrices: one compensator shared by both
    flap halves, the pitch rate through the roll-off of ``ase_filtered`` (two states, in a non-canonical basis),
    ``u = Cc x_c`` with the gains ``g_in``, ``g_out`` folded into ``Cc``: ``K_i(s) = g_i omega^2/(s^2 + 2 zeta
    omega s + omega^2)``. The loop gains of the case are 1 (``control.gains`` left out)."""
    from omase.control_law import Block, ControlLaw

    c = ase2(q_design=q_design)
    c.name = "ASE typical section, split flap, one compensator for both halves (law as matrices)"
    A, B, C, _ = Block("lowpass2", dict(ROLL_OFF)).realise()
    T = np.array([[1.0, 0.002], [-0.5, 0.003]])  # any invertible basis change: the law's states need not be canonical
    Ti = np.linalg.inv(T)
    Cc = np.vstack([g_in * C, g_out * C]) @ Ti
    c.law = ControlLaw.from_matrices(T @ A @ Ti, T @ B, Cc, np.zeros((2, 1)))
    c.G = np.ones((2, 1))
    return c


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else HERE
    cases = (
        ("hp1", hp1),
        ("karpel3", karpel3),
        ("ase", ase),
        ("ase2", ase2),
        ("ase_filtered", ase_filtered),
        ("ase_matrix", ase_matrix),
    )
    for name, make in cases:
        path = save_case(make(), out / f"{name}.yaml")
        case = load_case(path)
        fit = save_fit(case, fit_case(case))
        print(f"wrote {path} and its RFA fit {fit.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
