"""The Goland wing's zone design in design modes (cases/goland/study_structure.py, omase.structure.design_modes).

References: a fresh modal analysis of the modified FE model (new modes, new strip-theory tables, exact: no fit), the
AFW-like wing's multi-design basis (whose first coordinates are the baseline's modes by construction), central
differences of the fresh chain, and the committed report.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from omase.case import load_case, save_case
from omase.structure.beam import modal_analysis
from omase.structure.design_modes import design_mode_case, design_modes
from omase.structure.modification import ModalBasis, modified_matrices
from omase_test_support import ROOT, load_script

gen = load_script(ROOT / "cases" / "goland" / "generate.py", "goland_generate")
st = load_script(ROOT / "cases" / "goland" / "study_structure.py", "goland_study_structure")


@pytest.fixture(scope="module")
def case20():
    return load_case(st.CASE)


def test_design_modes_are_the_fe_modes_of_the_design(case20):
    """At the 30 % zone design the design modes are mass-normalised modes of Eq. 25-26 in the basis, and their
    frequencies those of a fresh modal analysis of the modified FE model: seen 0.08 % at most (the basis's
    truncation, docs/structure.md); limit 0.2 %."""
    basis = ModalBasis.from_design(case20.design)
    T, omega = design_modes(basis, st.P30, 6)
    Ms, Ks, _ = modified_matrices(basis, st.P30)
    assert T.T @ Ms @ T == pytest.approx(np.eye(6), abs=1e-12)
    assert T.T @ Ks @ T == pytest.approx(np.diag(omega**2), rel=1e-12, abs=1e-9 * omega[-1] ** 2)
    assert omega == pytest.approx(modal_analysis(gen.zone_beam(st.P30), 6).omega, rel=2e-3)


def test_design_mode_case_of_the_afw_like_basis_at_its_baseline_is_the_baseline_case():
    """The AFW-like multi-design basis keeps the baseline's modes as its first coordinates (omase.structure.basis),
    so its design modes at the baseline are those coordinates: structure, GAFs, control columns, the roll-rate
    sensor's row and its derivative, and the modal damping that follows the structure are the case's own leading
    blocks."""
    case = load_case(ROOT / "cases" / "afw_like" / "afw_like_structure.yaml")
    n = 6
    dm = design_mode_case(case, case.design["p0"], n)
    assert dm.Ms == pytest.approx(np.eye(n), abs=1e-10)
    assert dm.Ks == pytest.approx(case.Ks[:n, :n], rel=1e-9, abs=1e-6)
    scale = np.abs(case.Qs[:, :n, :n]).max()
    assert np.abs(dm.Qs - case.Qs[:, :n, :n]).max() < 1e-9 * scale
    assert np.abs(dm.Qc - case.Qc[:, :n, :]).max() < 1e-9 * np.abs(case.Qc).max()
    assert dm.sensors[0].modal == pytest.approx(case.sensors[0].modal[:n], rel=1e-9, abs=1e-12)
    assert dm.sensors[0].modal_d["y"] == pytest.approx(case.sensors[0].modal_d["y"][:n], rel=1e-9, abs=1e-12)
    assert np.diag(dm.Bs) == pytest.approx(np.diag(case.Bs)[:n], rel=1e-9, abs=1e-12)


def test_design_mode_case_is_a_valid_case_file(case20, tmp_path):
    """A design-mode case written and read back passes the case checks (its design arrays give its Ms, Ks at p0)
    and gives the same exact flutter point."""
    dm = design_mode_case(case20, st.P30, 6)
    back = load_case(save_case(dm, tmp_path / "design_modes.yaml"))
    assert back.design["p0"] == pytest.approx(st.P30, rel=0, abs=0)  # stored and read back (NPZ float64): exact
    assert st.exact(back)[0] == pytest.approx(st.exact(dm)[0], rel=1e-12)


def test_design_modes_follow_the_structure_where_the_baseline_modes_do_not(case20):
    """Exact q_f at the 30 % zone design: the design modes against a fresh 12-mode analysis, seen -0.09 %, limit
    0.3 %; the baseline's six modes with Eq. 25-26, seen +1.1 %, more than 1 % off."""
    ref = st.exact(st.fresh_case(st.P30, st.N_REF, case20))[0]
    assert st.exact(design_mode_case(case20, st.P30, 6))[0] == pytest.approx(ref, rel=3e-3)
    base = design_mode_case(case20, case20.design["p0"], 6)
    Ms, Ks, _ = modified_matrices(ModalBasis.from_design(base.design), st.P30)
    assert abs(st.exact(replace(base, Ms=Ms, Ks=Ks))[0] / ref - 1) > 1e-2


@pytest.fixture(scope="module")
def study(case20):
    return st.study(case20)


def test_design_cycles_converge_to_a_design_the_fresh_analysis_clears(study, case20):
    """The design cycles end converged (verified, first-order optimal, within 1e-3 of their design modes); at the
    final design the state-space q_f and omega_f are within 1 % of the fresh 12-mode analysis (seen 0.16 %, 0.22 %)
    and the fresh analysis meets q_f >= 1.44 q_d. The design of cycle 0 (the baseline's six modes) misses it on the
    fresh analysis (seen 12880 against 12960 Pa): the reason for the cycles."""
    run, checks, _ = study
    assert run.converged, run.message
    q_req = (1 + st.FM_REQ) * case20.q_design
    ref_key = f"reference: fresh {st.N_REF} modes (exact)"
    final = checks[1]["rows"]
    path, ref = final["design path (6 design modes, fit)"], final[ref_key]
    assert path["q_f"] == pytest.approx(ref["q_x"], rel=1e-2)
    assert path["omega_f"] == pytest.approx(ref["w_x"], rel=1e-2)
    assert ref["q_x"] >= q_req * (1 - 1e-4)
    assert checks[0]["rows"][ref_key]["q_x"] < q_req * (1 - 1e-3)


def test_structural_derivatives_against_central_differences(study):
    """At the baseline and the final design: the analytic derivatives of q_f and omega_f are those of the model the
    optimiser sees (its central differences: seen 7e-7 of the largest entry, limit 1e-5); the exact solution of the
    design modes re-solved at p +- h is the fresh chain's to 1.5e-4 (limit 1e-3), held within a cycle to 1.4e-3
    (limit 5e-3)."""
    _, _, ders = study
    for d in ders:
        for j in range(2):
            big = np.max(np.abs(d["chain"][j]))
            assert np.max(np.abs(d["analytic"][j] - d["own"][j])) < 1e-5 * big
            assert np.max(np.abs(d["resolved"][j] - d["chain"][j])) < 1e-3 * big
            assert np.max(np.abs(d["held"][j] - d["chain"][j])) < 5e-3 * big


def test_the_committed_report_is_what_the_study_writes(study, case20):
    """reports/goland/structure.md line for line, its numbers within their printed digits."""
    cmp = load_script(ROOT / "cases" / "afw_like" / "compare_designs.py", "afw_like_compare_designs")
    new = st.report(case20, *study).splitlines()
    ref = (ROOT / "reports" / "goland" / "structure.md").read_text().splitlines()
    assert len(new) == len(ref)
    diffs: list[str] = []
    for i, (a, b) in enumerate(zip(new, ref), 1):
        cmp._text(a, b, f"reports/goland/structure.md line {i}", 1e-6, 1e-9, diffs)
    assert not diffs, "\n".join(diffs[:10])


def test_design_cycles_need_a_basis_with_bounds(case20):
    """A case without structural design arrays, or without their bounds, is refused with the field named."""
    from omase.om.design_modes import optimise_design_modes

    with pytest.raises(ValueError, match="structure.design"):
        design_mode_case(replace(case20, design=None), st.P30, 6)
    d = {k: v for k, v in case20.design.items() if k not in ("lower", "upper")}
    with pytest.raises(ValueError, match="lower, upper"):
        optimise_design_modes(replace(case20, design=d), 6, st.slsqp)
