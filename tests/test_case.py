"""Case I/O: validation messages (exit 2, one line naming file and field) and exact round trip."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import yaml

from omase.case import load_case, save_case
from omase.cli import main
from omase_test_support import CASES


def _copy_case(tmp_path, name="ase"):
    for suffix in (".yaml", ".npz"):
        shutil.copy(CASES / f"{name}{suffix}", tmp_path / f"{name}{suffix}")
    return tmp_path / f"{name}.yaml"


def _edit_yaml(path, edit):
    data = yaml.safe_load(path.read_text())
    edit(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False))


def _edit_npz(path, edit):
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    edit(arrays)
    np.savez(path, **arrays)


def _run_expect_2(capsys, args):
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


YAML_ERRORS = [
    ("unknown top key", lambda d: d.update(extra=1), "unknown key 'extra'"),
    ("unknown nested key", lambda d: d["control"]["actuators"][0].update(gian=1), "control.actuators[0]"),
    ("bad format", lambda d: d.update(format="omase-case/2"), "format"),
    ("negative b", lambda d: d["reference"].update(semichord=-1.0), "reference.semichord"),
    ("zero V", lambda d: d["reference"].update(velocity=0.0), "reference.velocity"),
    ("negative q_design", lambda d: d["analysis"].update(q_design=-5.0), "analysis.q_design"),
    ("nan q_max", lambda d: d["analysis"].update(q_max=float("nan")), "analysis.q_max"),
    ("inf q_max", lambda d: d["analysis"].update(q_max=float("inf")), "analysis.q_max"),
    ("gain shape", lambda d: d["control"].update(gains=[[0.1, 0.2]]), "control.gains"),
    ("complex gain string", lambda d: d["control"].update(gains=[["1+2j"]]), "control.gains"),
    ("sensor length", lambda d: d["control"]["sensors"][0].update(modal=[1.0]), "control.sensors[0].modal"),
    ("sensor kind", lambda d: d["control"]["sensors"][0].update(kind="strain"), "control.sensors[0].kind"),
    (
        "unknown surface",
        lambda d: d["control"]["actuators"][0].update(surface="rudder"),
        "control.actuators[0].surface",
    ),
    ("missing npz", lambda d: d["structure"].update(npz="nope.npz"), "structure.npz"),
    ("bad rfa method", lambda d: d["aerodynamics"]["rfa"].update(method="pade"), "aerodynamics.rfa.method"),
    ("negative lag", lambda d: d["aerodynamics"]["rfa"].update(lags=[0.1, -0.2]), "aerodynamics.rfa.lags"),
    ("missing reference", lambda d: d.pop("reference"), "reference"),
]


@pytest.mark.parametrize("label,edit,field", YAML_ERRORS, ids=[e[0] for e in YAML_ERRORS])
def test_yaml_errors_exit_2_naming_file_and_field(tmp_path, capsys, label, edit, field):
    path = _copy_case(tmp_path)
    _edit_yaml(path, edit)
    line = _run_expect_2(capsys, ["flutter", str(path)])
    assert str(path) in line or "nope.npz" in line
    assert field in line


NPZ_ERRORS = [
    ("Ms not square", lambda a: a.update(Ms=np.ones((2, 3))), "Ms"),
    ("Ks size differs from Ms", lambda a: a.update(Ks=np.eye(3)), "Ks"),
    ("Ks NaN", lambda a: a["Ks"].__setitem__((0, 0), np.nan), "Ks"),
    ("Ms complex", lambda a: a.update(Ms=a["Ms"] + 1j), "Ms"),
    ("k not increasing", lambda a: a["k"].__setitem__(3, a["k"][2]), "k"),
    ("k without zero", lambda a: a.update(k=a["k"] + 0.001), "k"),
    ("Qs inf", lambda a: a["Qs"].__setitem__((1, 0, 0), np.inf), "Qs"),
    ("Qc missing", lambda a: a.pop("Qc"), "Qc"),
    ("Qs wrong shape", lambda a: a.update(Qs=a["Qs"][:, :1, :]), "Qs"),
]


@pytest.mark.parametrize("label,edit,field", NPZ_ERRORS, ids=[e[0] for e in NPZ_ERRORS])
def test_npz_errors_exit_2_naming_file_and_field(tmp_path, capsys, label, edit, field):
    path = _copy_case(tmp_path)
    _edit_npz(tmp_path / "ase.npz", edit)
    line = _run_expect_2(capsys, ["flutter", str(path)])
    assert "ase.npz" in line
    assert f": {field}:" in line


def test_missing_file_and_bad_yaml(tmp_path, capsys):
    line = _run_expect_2(capsys, ["flutter", str(tmp_path / "absent.yaml")])
    assert "absent.yaml" in line and "not found" in line
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: [unclosed\n")
    line = _run_expect_2(capsys, ["margins", str(bad)])
    assert "bad.yaml" in line and "YAML" in line


def test_bad_command_line_values_exit_2(tmp_path, capsys):
    path = _copy_case(tmp_path)
    line = _run_expect_2(capsys, ["flutter", str(path), "--q-max", "-1"])
    assert line.startswith("omase: error: --q-max:")  # the option that is wrong, not the case field
    line = _run_expect_2(capsys, ["flutter", str(path), "--density", "0"])
    assert "--density" in line
    hp1 = _copy_case(tmp_path, "hp1")
    line = _run_expect_2(capsys, ["margins", str(hp1), "--q-design", "1000"])
    assert "control" in line


@pytest.mark.parametrize("name", ["hp1", "karpel3", "ase"])
def test_round_trip_is_exact(tmp_path, name):
    case = load_case(CASES / f"{name}.yaml")
    out = save_case(case, tmp_path / "copy" / f"{name}.yaml")
    again = load_case(out)
    for field in ("name", "units", "b", "V", "modes", "rfa", "surfaces", "q_design", "q_max", "density", "has_Bs"):
        assert getattr(again, field) == getattr(case, field), field
    for field in ("Ms", "Ks", "Bs", "Mc", "k", "Qs", "Qc", "G"):
        a, b = getattr(again, field), getattr(case, field)
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), field
    assert again.actuators == case.actuators
    assert [(s.name, s.kind) for s in again.sensors] == [(s.name, s.kind) for s in case.sensors]
    for s1, s2 in zip(again.sensors, case.sensors):
        assert np.array_equal(s1.modal, s2.modal)
    # And a second save writes the same YAML text.
    out2 = save_case(again, tmp_path / "copy2" / f"{name}.yaml")
    assert out2.read_text() == out.read_text()


def test_damping_set_in_code_is_saved(tmp_path):
    case = load_case(CASES / "hp1.yaml")
    case.Bs = np.diag([1.0, 2.0])
    again = load_case(save_case(case, tmp_path / "damped.yaml"))
    assert np.array_equal(again.Bs, case.Bs) and again.has_Bs
