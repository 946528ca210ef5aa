"""NASTRAN import of the BAH wing SOL 145 run (docs/benchmarks.md section 4), from the vendored run in
cases/bah/nastran."""

from __future__ import annotations

import json

import numpy as np
import pytest

from omase.case import load_case
from omase.cli import main
from omase.stability.flutter import matched_flutter
from omase.stability.frequency_domain import FDSystem, exact_matched
from omase_test_support import ROOT

BAH = ROOT / "cases" / "bah" / "nastran"
# docs/benchmarks.md section 4: the exact g = 0 points of these QHH at rho = 1.225 (cubic spline in k, no damping).
EXACT = {"0.2": (394.14, 3.178), "0.0": (394.73, None)}


def _import(mach: str, out, *extra: str) -> int:
    files = ["--op4", str(BAH / "bah_plane_qhh.op4"), "--f06", str(BAH / "bah_plane_qhh.f06")]
    return main(["import-nastran", str(BAH / "bah_plane_qhh.bdf"), *files, "--mach", mach, *extra, "-o", str(out)])


@pytest.fixture(scope="module")
def bah(tmp_path_factory):
    """The default import (the automatic fit): no setting given by hand."""
    out = tmp_path_factory.mktemp("bah") / "bah.yaml"
    assert _import("0.2", out) == 0
    return load_case(out)


def test_import_reads_the_run_as_nastran_wrote_it(bah):
    from omase.nastran import read_op4_matrices

    assert bah.n == 10 and bah.b == 2.0  # AERO refc = 4
    assert np.count_nonzero(np.diag(bah.Ks) == 0.0) == 2  # the two rigid-body modes are present
    assert np.diag(bah.Ks)[2] == pytest.approx(2.377467e2) and np.allclose(np.diag(bah.Ms), 1.0)
    assert not bah.has_Bs  # TABDMP1 exists but no SDAMP selects it
    # MKAERO1 order: M = 0.2 is matrices 9-16 (k = 0.001 ... 1.5) and 24-30 (k = 2 ... 10), counting from 1.
    mats = read_op4_matrices(BAH / "bah_plane_qhh.op4")
    assert np.array_equal(bah.k, [0.0, 0.001, 0.05, 0.1, 0.2, 0.5, 1.0, 1.2, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 10.0])
    assert np.array_equal(bah.Qs[1], -mats[8]) and np.array_equal(bah.Qs[9], -mats[23])  # Qs = -QHH
    assert np.array_equal(bah.Qs[0], -mats[8].real)  # Q(0) from the lowest k
    assert bah.rfa == {"method": "minimum-state", "auto": True}


def test_exact_solution_of_the_qhh_is_the_reference(bah):
    """The verifier itself against docs/benchmarks.md: 394.14 m/s at 3.178 Hz (Mach 0.2, spline in k)."""
    ex = exact_matched(FDSystem.from_case(bah), 1.225, bah.q_max)
    V, f = EXACT["0.2"]
    assert ex.V_f == pytest.approx(V, abs=0.005) and ex.omega_f / (2 * np.pi) == pytest.approx(f, abs=5e-4)


@pytest.mark.parametrize("mach", ["0.2", "0.0"])
def test_default_import_flutters_within_one_percent_of_the_exact_point(tmp_path, capsys, mach):
    """docs/benchmarks.md section 4: Mach 0.2 394.14 m/s at 3.178 Hz, Mach 0 394.73 m/s (the first version of the
    importer's default fit jumped to the 9.9 Hz hump mode at 534 m/s); the JSON carries its verification."""
    out = tmp_path / "bah.yaml"
    assert _import(mach, out) == 0
    capsys.readouterr()
    assert main(["flutter", str(out), "--density", "1.225", "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    V, f = EXACT[mach]
    assert js["V_f"] == pytest.approx(V, rel=1e-2)
    if f is not None:
        assert js["omega_f"] / (2 * np.pi) == pytest.approx(f, rel=1e-2)
    v = js["verification"]
    assert v["ok"] and v["V_f_exact"] == pytest.approx(V, abs=0.005) and abs(v["q_f_error"]) <= 0.01
    # The rigid-body roots are there (and unstable at the lowest speeds): listed with the flag, not flutter.
    assert js["unstable_at_start"] and all(r["rigid_body"] for r in js["unstable_at_start"])


def test_committed_case_is_the_default_import(bah):
    """cases/bah/bah.yaml is what the default import writes (import_bah.py passes nothing by hand)."""
    committed = load_case(ROOT / "cases" / "bah" / "bah.yaml")
    assert committed.rfa == bah.rfa and np.array_equal(committed.Qs, bah.Qs) and np.array_equal(committed.Ks, bah.Ks)


def test_bad_import_inputs_exit_2(tmp_path, capsys):
    code = _import("0.8", tmp_path / "x.yaml")
    err = capsys.readouterr().err
    assert code == 2 and "Mach 0.8 not tabulated" in err and len(err.strip().splitlines()) == 1


def test_tabdmp1_damping_applies_when_sdamp_selects_it(tmp_path):
    """docs/benchmarks.md section 4: with the deck's TABDMP1 applied, the g = 0 point moves to 408.7 m/s, 3.153 Hz."""
    import shutil

    from omase.analysis import model_of

    for f in BAH.iterdir():
        shutil.copy(f, tmp_path / f.name)
    deck = tmp_path / "bah_plane_qhh.bdf"
    deck.chmod(0o644)
    deck.write_text(deck.read_text().replace("METHOD = 401", "METHOD = 401\nSDAMP = 2001"))
    out = tmp_path / "damped.yaml"
    code = main(
        [
            "import-nastran",
            str(deck),
            "--op4",
            str(tmp_path / "bah_plane_qhh.op4"),
            "--f06",
            str(tmp_path / "bah_plane_qhh.f06"),
            "--mach",
            "0.2",
            "-o",
            str(out),
        ]
    )
    assert code == 0
    case = load_case(out)
    w = np.sqrt(np.diag(case.Ks))
    g = np.interp(w / (2 * np.pi), [0.0, 100.0], [0.01, 0.005])  # TABDMP1 2001
    assert np.allclose(np.diag(case.Bs), g * w * np.diag(case.Ms))  # B = g omega m per mode
    res = matched_flutter(model_of(case), 1.225, case.q_max)
    # docs/benchmarks.md section 4: with the TABDMP1 damping the exact g = 0 point is 408.7 m/s at 3.153 Hz.
    assert res.V_f == pytest.approx(408.7, rel=1e-2) and res.omega_f / (2 * np.pi) == pytest.approx(3.153, rel=1e-2)
    ex = exact_matched(FDSystem.from_case(case), 1.225, case.q_max)
    assert ex.V_f == pytest.approx(408.7, abs=0.05) and ex.omega_f / (2 * np.pi) == pytest.approx(3.153, abs=5e-4)


def test_op4_reader_handles_both_pynastran_apis(monkeypatch, tmp_path):
    """pyNastran 1.3.x returns (form, array) or (forms, arrays); 1.4.x returns Matrix objects whose
    .data is an array or a list (repeated names). numpy >= 2 installs 1.3.4, so 1.4.x shapes are
    exercised here with stand-ins of exactly those shapes."""
    import pyNastran.op4.op4 as op4mod

    from omase.nastran import read_op4_matrices

    a, b = np.eye(2) * (1 + 1j), np.ones((2, 2)) * 2j

    class Matrix:
        def __init__(self, data):
            self.form, self.data = 1, data

    shapes = {
        "1.3 single": {"QHH": (1, a)},
        "1.3 repeated": {"QHH": ([1, 1], [a, b])},
        "1.4 single": {"QHH": Matrix(a)},
        "1.4 data list": {"QHH": Matrix([a, b])},
        "1.4 list": {"QHH": [Matrix(a), Matrix(b)]},
    }
    f = tmp_path / "x.op4"
    f.write_text("stand-in")
    for label, result in shapes.items():
        monkeypatch.setattr(op4mod.OP4, "read_op4", lambda self, fn, result=result: result)
        mats = read_op4_matrices(f)
        assert np.array_equal(mats[0], a), label
        if "single" not in label:
            assert len(mats) == 2 and np.array_equal(mats[1], b), label
