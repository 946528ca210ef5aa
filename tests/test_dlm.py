"""Doublet-lattice GAFs through PanelAero: steady lift slope, 2-D limit, mirroring, cache, Goland flutter."""

from __future__ import annotations

import numpy as np
import pytest

from omase.aero.dlm import dlm_gaf, mirrored, trapezoid_grid
from omase.aero.theodorsen import section_gaf
from omase_test_support import ROOT, load_script


def _rigid_modes(b: float, x_ref: float):
    """Plunge (h/b, down) and pitch (nose up about x_ref) of a rigid wing, in omase's section coordinates."""

    def modes(P):
        z = np.column_stack([-b * np.ones(len(P)), -(P[:, 0] - x_ref)])
        dz = np.column_stack([np.zeros(len(P)), -np.ones(len(P))])
        return z, dz

    return modes


@pytest.mark.parametrize("AR", [4.0, 8.0])
def test_steady_lift_slope_within_five_percent_of_helmbold(AR):
    c, b = 1.0, 0.5
    grid = trapezoid_grid(AR * c / 2, c, c, 0.0, 8, 16)
    Q = dlm_gaf(grid, _rigid_modes(b, 0.25), [0.0], b, 0.0, symmetric=True)
    # Generalized force on h/b per unit pitch = b * lift, so CL_alpha = Q[h, alpha] / (b S) (h is down).
    cla = Q[0, 0, 1].real / (b * AR * c * c / 2)
    helmbold = 2 * np.pi * AR / (2 + np.sqrt(AR * AR + 4))
    assert cla == pytest.approx(helmbold, rel=5e-2)


def test_high_aspect_ratio_wing_approaches_theodorsen():
    """A rectangular wing of aspect ratio 40 in plunge and pitch: every term within 5 % (real part) of
    2-D Theodorsen times the span, the finite-span correction being about 2/AR."""
    c, b, a = 1.0, 0.5, -0.2
    span = 20.0
    grid = trapezoid_grid(span, c, c, 0.0, 6, 40)
    ks = np.array([0.05, 0.2])
    Q = dlm_gaf(grid, _rigid_modes(b, b * (1 + a)), ks, b, 0.0, symmetric=True)
    ratio = Q / (span * section_gaf(ks, b, a))
    assert np.all(np.abs(ratio.real - 1) < 0.05) and np.all(np.abs(ratio.imag) < 0.07)


def test_explicit_mirroring_and_cache(tmp_path):
    grid = trapezoid_grid(2.0, 1.0, 0.6, 0.3, 4, 6, hinges=[0.75])
    full = mirrored(grid)
    n = grid["n"]
    assert full["n"] == 2 * n and np.allclose(full["offset_j"][n:, 1], -grid["offset_j"][:, 1])
    assert np.all(full["offset_P3"][:, 1] > full["offset_P1"][:, 1])  # every panel left to right
    # The hinge at 75 % chord is a panel boundary: some panel of the first strip starts exactly there.
    per_strip = n // 6
    y_mid = grid["offset_l"][0, 1]
    le, chord = 0.3 * y_mid / 2.0, 1.0 + (0.6 - 1.0) * y_mid / 2.0
    starts = (grid["offset_l"][:per_strip, 0] - 0.25 * grid["l"][:per_strip] - le) / chord
    assert np.any(np.isclose(starts, 0.75, atol=1e-12)), starts
    modes = _rigid_modes(0.5, 0.25)
    sym = dlm_gaf(grid, modes, [0.3], 0.5, 0.0, symmetric=True, cache_dir=tmp_path)
    anti = dlm_gaf(grid, modes, [0.3], 0.5, 0.0, symmetric=False, cache_dir=tmp_path)
    assert abs(anti[0, 0, 1]) < abs(sym[0, 0, 1])  # antisymmetric heave of a half wing lifts less
    assert len(list(tmp_path.glob("dlm-*.npz"))) == 2
    again = dlm_gaf(grid, modes, [0.3], 0.5, 0.0, symmetric=True, cache_dir=tmp_path)
    assert np.array_equal(again, sym)


def test_new_modes_on_the_same_wing_reuse_its_pressure_influence(tmp_path, monkeypatch):
    """A new set of modes (a new structural design) on a wing already solved: the same GAFs, bit for bit, as a
    first solve with the PanelAero influence matrices computed afresh, and no PanelAero call (from memory in
    this process, from the disk cache in a new one)."""
    import omase.aero.dlm as dlm

    grid = trapezoid_grid(2.0, 1.0, 0.6, 0.3, 4, 6, hinges=[0.75])
    ks = [0.0, 0.3]
    first = dlm_gaf(grid, _rigid_modes(0.5, 0.25), ks, 0.5, 0.5, symmetric=False, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("aic-*.npz"))) == 2  # one per k
    monkeypatch.setattr(dlm, "_AIC", {})
    fresh_pitch = dlm_gaf(grid, _rigid_modes(0.5, 0.4), ks, 0.5, 0.5, symmetric=False)  # PanelAero afresh
    monkeypatch.setattr(dlm, "_AIC", {})  # a new process: only the disk cache

    def no_panelaero():
        raise AssertionError("PanelAero solved again")

    monkeypatch.setattr(dlm, "_panelaero", no_panelaero)
    again = dlm_gaf(grid, _rigid_modes(0.5, 0.4), ks, 0.5, 0.5, symmetric=False, cache_dir=tmp_path)
    assert np.array_equal(again, fresh_pitch) and not np.array_equal(again, first)
    again_mem = dlm_gaf(grid, _rigid_modes(0.5, 0.4), ks, 0.5, 0.5, symmetric=False)  # from memory now
    assert np.array_equal(again_mem, fresh_pitch)


def test_goland_doublet_lattice_flutter_beside_sharpy():
    """docs/benchmarks.md section 3: SHARPy's UVLM gives 166 m/s at rho = 1.02; a DLM result belongs in
    roughly 155-170 m/s (coarse 6 x 16 mesh here, the case uses 8 x 24)."""
    from omase.fits import fit_case
    from omase.stability.flutter import matched_flutter
    from omase.statespace import ASEModel

    gen = load_script(ROOT / "cases" / "goland" / "generate.py", "goland_generate")
    case = gen.goland_dlm(mesh=(6, 16), cache_dir=None)
    res = matched_flutter(ASEModel.from_case(case, fit_case(case)), 1.02, case.q_max)
    assert 155.0 <= res.V_f <= 170.0
    assert res.omega_f == pytest.approx(70.0, rel=0.03)
