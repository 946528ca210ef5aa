"""Goland wing: beam FE frequencies, strip-theory flutter (docs/benchmarks.md section 3), EI/GJ derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from omase.analysis import model_of, sensitivities
from omase.case import load_case, save_case
from omase.stability.flutter import flutter, matched_flutter
from omase.structure.beam import Beam, interpolate, modal_analysis
from omase_test_support import ROOT, load_script

goland_gen = load_script(ROOT / "cases" / "goland" / "generate.py", "goland_generate")

CASE = ROOT / "cases" / "goland" / "goland.yaml"


def test_goland_fe_frequencies_within_0p3_percent():
    """docs/benchmarks.md section 3 (40 elements); seen 0.02 %, 0.14 %, 0.13 %."""
    md = modal_analysis(goland_gen.beam(), 3)
    assert md.omega == pytest.approx([48.15, 95.71, 243.8], rel=3e-3)


@pytest.mark.parametrize("rho,V_ref,w_ref", [(1.225, 136.96, 70.02), (1.02, 146.7, 69.7)])
def test_goland_strip_theory_matched_flutter_within_half_a_percent(rho, V_ref, w_ref):
    """docs/benchmarks.md section 3. Seen +0.26 % / +0.18 % at sea level, +0.13 % / -0.08 % at rho = 1.02: the
    case's modal model against the reference's (on the case's own tables the exact q_f is within 0.03 % of the
    state space: omase flutter cases/goland/goland.yaml --json), so the limit is twice the larger."""
    case = load_case(CASE)
    res = matched_flutter(model_of(case), rho, case.q_max)
    assert res.V_f == pytest.approx(V_ref, rel=5e-3)
    assert res.omega_f == pytest.approx(w_ref, rel=5e-3)


def test_element_stiffness_derivatives_match_central_differences():
    """struct[EI_e], struct[GJ_e]: Eq. 25-26 chained with Eq. 18, against FD of the full solver."""
    case = load_case(CASE)
    model = model_of(case)
    analytic = sensitivities(model, case.q_max, None)["d"]["q_f"]
    names = list(case.design["names"])
    for name in ("EI_0", "GJ_0", "GJ_20", "EI_10"):
        i = names.index(name)
        h = 1e-5
        qp = flutter(model.with_(Ks=model.Ks + h * case.design["dKs"][i]), case.q_max).q_f
        qm = flutter(model.with_(Ks=model.Ks - h * case.design["dKs"][i]), case.q_max).q_f
        fd = (qp - qm) / (2 * h)
        assert analytic[f"struct[{name}]"] == pytest.approx(fd, rel=1e-5), name


def test_design_variables_round_trip(tmp_path):
    case = load_case(CASE)
    again = load_case(save_case(case, tmp_path / "goland.yaml"))
    for k, v in case.design.items():
        assert np.array_equal(again.design[k], v), k


def test_interpolation_position_derivatives():
    bm = goland_gen.beam()
    phi = modal_analysis(bm, 4).phi
    y, x, h = 2.31, 0.2, 1e-6
    at = interpolate(bm, phi, y, x)
    for key, dkey, arg in (
        ("z", "dz_dy", "y"),
        ("slope", "dslope_dy", "y"),
        ("twist", "dtwist_dy", "y"),
        ("z", "dz_dx", "x"),
    ):
        p = interpolate(bm, phi, y + h, x) if arg == "y" else interpolate(bm, phi, y, x + h)
        m = interpolate(bm, phi, y - h, x) if arg == "y" else interpolate(bm, phi, y, x - h)
        assert np.allclose(at[dkey], (p[key] - m[key]) / (2 * h), rtol=1e-6, atol=1e-8 * np.abs(at[key]).max())
    # At a node the interpolation returns the nodal dofs.
    node = 10
    at = interpolate(bm, phi, bm.y[node])
    assert np.allclose(at["z"], phi[3 * node]) and np.allclose(at["twist"], phi[3 * node + 2])


def test_free_roll_half_wing_has_a_rigid_roll_mode():
    bm = Beam.uniform(6.096, 20, 9.77e6, 0.99e6, 35.71, 0.18, 8.64, bc="free-roll")
    md = modal_analysis(bm, 3)
    assert md.omega[0] == 0.0 and md.omega[1] > 50
    roll = md.phi[:, 0]
    w, slope = roll[0::3], roll[1::3]
    # Eigenvector of a zero eigenvalue: exact in theory, round-off ~1e-10 relative in practice.
    assert np.allclose(w, slope[0] * bm.y, atol=1e-8 * abs(w).max())  # w = y * roll angle
    assert np.allclose(roll[2::3], 0.0, atol=1e-8 * abs(w).max())  # no twist


def test_lumped_mass_design_variable_is_linear():
    """M_i/p_i of a lumped mass (Eq. 26): M(p) = M0 + p dM with the offset and inertia of the mass."""
    from omase.structure.beam import LumpedMass, assemble

    bm = goland_gen.beam()
    bm.lumped = [LumpedMass(node=40, m=5.0, x=0.3, I=0.2)]
    K, M, parts = assemble(bm)
    bare = goland_gen.beam()
    _, M0, _ = assemble(bare)
    dM = parts["mass"][0]
    assert np.allclose(M, M0 + dM)
    i = 3 * 40
    assert dM[i, i] == 5.0 and dM[i, i + 2] == pytest.approx(-1.5) and dM[i + 2, i + 2] == pytest.approx(5 * 0.09 + 0.2)
    # A tip mass lowers the frequencies (Rayleigh).
    assert np.all(modal_analysis(bm, 3).omega < modal_analysis(bare, 3).omega)


def test_zone_design_30_percent_away_in_the_multi_design_basis():
    """The Goland wing's zone design (EI and GJ of four spanwise zones) 30 % away from the baseline (EI 1.3, 0.7,
    1.3, 0.7; GJ 0.7, 1.3, 0.7, 1.3): the exact flutter dynamic pressure at 140 m/s of Eq. 25-26 in the 20-vector
    multi-design basis against a fresh modal analysis of the modified FE model with 12 modes (converged: 6 modes move
    it 1e-5), both on their own strip-theory tables (no fit). Seen: -0.12 % (the baseline's six modes: +1.1 %; a
    uniform scaling would leave the modes unchanged, so a zone design is the test). Limit 0.5 %, asserted; the
    baseline's six modes at more than 1 %."""
    from omase.aero.strip import strip_gaf
    from omase.gaf import GAF
    from omase.stability.frequency_domain import FDSystem, exact_flutter
    from omase.structure.beam import assemble

    gen = goland_gen
    kt = gen.K_TABLE_HIGH
    p = np.r_[[1.3, 0.7, 1.3, 0.7], [0.7, 1.3, 0.7, 1.3]]
    K, M, _ = assemble(gen.zone_beam(p))

    def q_f(phi):
        n = phi.shape[1]
        Q = strip_gaf(gen.beam(), phi, kt, gen.B, gen.A)
        z = np.zeros((n, 0))
        sysx = FDSystem(
            phi.T @ M @ phi, phi.T @ K @ phi, np.zeros((n, n)), z, GAF(kt, Q), gen.B, 140.0, [], [], [], z.T
        )
        return exact_flutter(sysx, 30000.0).q_f

    ref = q_f(modal_analysis(gen.zone_beam(p), 12).phi)
    assert q_f(gen.design_basis().Psi) == pytest.approx(ref, rel=5e-3)
    assert abs(q_f(modal_analysis(gen.beam(), gen.N_MODES).phi) / ref - 1) > 1e-2
