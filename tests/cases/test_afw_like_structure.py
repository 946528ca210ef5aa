"""The AFW-like wing's structural design path: the multi-design modal basis of afw_like_structure.yaml against fresh
modal analyses of the modified FE model (new modes, new doublet-lattice tables: the reference, computed here), the
case's design arrays (design point, bounds, mass) and their refusals."""

from __future__ import annotations

import shutil

import numpy as np
import openmdao.api as om
import pytest

from omase.case import load_case
from omase.cli import main
from omase.om.group import problem_from_case
from omase.stability.frequency_domain import FDSystem, exact_flutter
from omase.structure.beam import assemble, modal_analysis
from omase.structure.modification import ModalBasis, modal_damping, modified_matrices
from omase_test_support import ROOT, load_script

HERE = ROOT / "cases" / "afw_like"
CASE = HERE / "afw_like_structure.yaml"
gen = load_script(HERE / "generate.py", "afw_like_generate_structure")


@pytest.fixture(scope="module")
def case():
    return load_case(CASE)


def _basis(case) -> ModalBasis:
    return ModalBasis.from_design(case.design)


def _lowest(sysx: FDSystem) -> float:
    ex = exact_flutter(sysx, 6.0)
    return min(q for q in (ex.q_f, ex.divergence_q) if q is not None)


def test_the_case_carries_its_design_point_bounds_and_mass(case):
    d = case.design
    assert list(d["names"]) == [f"gauge_zone_{z}" for z in range(1, 5)] + ["balance_mass"]
    assert np.array_equal(d["p0"], [1, 1, 1, 1, 0]) and np.array_equal(d["lower"], [0.5] * 4 + [0])
    assert np.array_equal(d["upper"], [2] * 4 + [1])
    # The structural mass is the FE beam's, computed here from the generator's own beam at a design.
    p = np.array([1.5, 0.7, 1.2, 0.9, 0.6])
    assert _basis(case).mass(p) == pytest.approx(gen.wing_mass(gen.fe_beam(p)), rel=1e-12)
    # At the baseline the generalized matrices are the case's own, the first six coordinates its vibration modes.
    Ms, Ks, _ = modified_matrices(_basis(case), d["p0"])
    assert np.allclose(Ms, case.Ms, atol=1e-12) and np.allclose(Ks, case.Ks, rtol=1e-9, atol=1e-9 * abs(Ks).max())
    fresh = modal_analysis(gen.beam(), 6)
    assert np.allclose(np.sqrt(np.diag(case.Ks)[:6] / np.diag(case.Ms)[:6]), fresh.omega, rtol=1e-9, atol=1e-6)


def test_design_problem_starts_at_the_case_point_within_its_bounds(case):
    prob = problem_from_case(case, driver=om.ScipyOptimizeDriver(), struct="case")
    assert np.array_equal(prob.get_val("p_struct"), case.design["p0"])
    meta = prob.model.get_design_vars(use_prom_ivc=True)["p_struct"]
    assert np.allclose(meta["lower"], case.design["lower"]) and np.allclose(meta["upper"], case.design["upper"])
    prob.run_model()
    assert prob.get_val("mass_struct")[0] == pytest.approx(_basis(case).mass(case.design["p0"]), rel=1e-12)
    prob.cleanup()


# Designs far from the baseline: a corner of the box (zone gauges 2 / 0.5 alternating, the balance mass on) and the
# structure study's w = 4 design of the six-mode basis (where that basis was 14 % off a fresh analysis in q_f).
FAR = {"alternating corner": [2.0, 0.5, 2.0, 0.5, 1.0], "study w = 4": [1.909, 1.110, 1.039, 0.5, 0.0]}


@pytest.mark.parametrize("name", list(FAR))
def test_design_path_matches_a_fresh_modal_analysis_far_from_the_baseline(case, name):
    """The exact lowest instability at the start law's gains of the design path (Eq. 25-26 in the multi-design
    basis, the case's tables) against a fresh modal analysis of the modified FE model with 24 modes on its own
    doublet-lattice tables (converged in modes: 12 to 30 modes move it < 0.2 %), both with modal damping of their own
    modes. Seen: +0.23 % and +0.06 %; the issue asks 1 %. The baseline's six modes with the same Eq. 25-26 are
    74 % and 36 % low (the error this path removes): more than 5 % asserted."""
    p = np.array(FAR[name])
    Ms, Ks, Mc = modified_matrices(_basis(case), p)
    path = FDSystem.from_case(case)
    path.Ms, path.Ks, path.Mc = Ms, Ks, Mc
    path.Bs = modal_damping(Ms, Ks, float(case.design["zeta"]))  # the damping follows the structure
    bm = gen.fe_beam(p)
    K, M, _ = assemble(bm)
    compare = load_script(HERE / "compare_bases.py", "afw_like_compare_bases")
    md = modal_analysis(bm, compare.N_REF)
    ref = _lowest(compare.exact_system(md.phi, md.phi.T @ M @ md.phi, md.phi.T @ K @ md.phi, case.G))
    assert _lowest(path) == pytest.approx(ref, rel=1e-2)
    six = gen.structural_basis()[0]
    Ms6, Ks6, _ = modified_matrices(six, p)
    old = FDSystem.from_case(load_case(HERE / "afw_like.yaml"))
    old.Ms, old.Ks = Ms6, Ks6
    assert abs(_lowest(old) / ref - 1) > 0.05


def _copy(tmp_path):
    for f in HERE.glob("afw_like_structure*"):
        shutil.copy(f, tmp_path / f.name)
    return tmp_path / CASE.name


def _edit_design(path, edit):
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    edit(arrays)
    np.savez(path, **arrays)


DESIGN_ERRORS = [
    ("p0 outside its bounds", lambda a: a["p0"].__setitem__(0, 3.0), "p0", "outside its bounds"),
    ("p0 of another length", lambda a: a.update(p0=np.ones(3)), "p0", "expected shape (5)"),
    ("mass0 without dmass", lambda a: a.pop("dmass"), "dmass", "mass0 and dmass come together"),
    ("matrices not the case's at p0", lambda a: a.update(p0=np.ones(5)), "Ms0, dMs", "at p = p0"),
    ("zeta out of range", lambda a: a.update(zeta=np.array(1.5)), "zeta", "expected 0 <= zeta < 1"),
    ("zeta not the case's Bs", lambda a: a.update(zeta=np.array(0.02)), "zeta", "must give the case's Bs"),
]


@pytest.mark.parametrize("label,edit,field,words", DESIGN_ERRORS, ids=[e[0] for e in DESIGN_ERRORS])
def test_design_arrays_refused_with_file_and_field(tmp_path, capsys, label, edit, field, words):
    path = _copy(tmp_path)
    _edit_design(tmp_path / "afw_like_structure.design.npz", edit)
    assert main(["flutter", str(path)]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert "afw_like_structure.design.npz" in err[0] and f"{field}" in err[0] and words in err[0], err[0]
