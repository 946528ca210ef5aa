"""NASTRAN import of the BAH wing SOL 145 run (BENCHMARKS.md section 4); skipped without the data."""

from __future__ import annotations

import numpy as np
import pytest

from omase.case import load_case
from omase.cli import main
from omase.stability.flutter import matched_flutter
from omase.stability.frequency_domain import matched_flutter_exact, tabulated_gaf
from omase_test_support import SHARED

BAH = SHARED / "data" / "nastran" / "bah_plane"
pytestmark = pytest.mark.skipif(not (BAH / "bah_plane_qhh.op4").is_file(), reason="../shared/data is absent")
pytest.importorskip("pyNastran")


def _import(mach: str, out, *extra: str) -> int:
    files = ["--op4", str(BAH / "bah_plane_qhh.op4"), "--f06", str(BAH / "bah_plane_qhh.f06")]
    return main(["import-nastran", str(BAH / "bah_plane_qhh.bdf"), *files, "--mach", mach, *extra, "-o", str(out)])


@pytest.fixture(scope="module")
def bah(tmp_path_factory):
    out = tmp_path_factory.mktemp("bah") / "bah.yaml"
    code = _import("0.2", out, "--exact-k", "0.1")
    assert code == 0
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


def test_matched_flutter_within_one_percent_of_nastran(bah):
    """NASTRAN PK: V_F ~ 394 m/s, f_F ~ 3.18 Hz; the exact g = 0 point of these QHH is 394.15 m/s, 3.178 Hz."""
    from omase.analysis import model_of

    res = matched_flutter(model_of(bah), 1.225, bah.q_max)
    assert res.V_f == pytest.approx(394.0, rel=1e-2)
    assert res.omega_f / (2 * np.pi) == pytest.approx(3.18, rel=1e-2)
    exact = matched_flutter_exact(bah.Ms, bah.Ks, tabulated_gaf(bah.k[1:], bah.Qs[1:]), bah.b, 1.225, 0.02, 1.5)
    V, w, _ = exact[0]
    assert V == pytest.approx(394.15, rel=1e-3) and w / (2 * np.pi) == pytest.approx(3.178, rel=1e-3)
    assert res.V_f == pytest.approx(V, rel=3e-3)
    # The rigid-body roots are there (and unstable at the lowest speeds), reported but not taken as flutter.
    assert res.rigid_branches and all(rigid for _, rigid in res.unstable_roots_at_start)


def test_bad_import_inputs_exit_2(tmp_path, capsys):
    code = _import("0.8", tmp_path / "x.yaml")
    err = capsys.readouterr().err
    assert code == 2 and "Mach 0.8 not tabulated" in err and len(err.strip().splitlines()) == 1


def test_tabdmp1_damping_applies_when_sdamp_selects_it(tmp_path):
    """BENCHMARKS.md section 4: with the deck's TABDMP1 applied, the g = 0 point moves to 408.7 m/s, 3.153 Hz."""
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
            "--exact-k",
            "0.1",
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
    assert res.V_f == pytest.approx(408.7, rel=1e-2) and res.omega_f / (2 * np.pi) == pytest.approx(3.153, rel=1e-2)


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
