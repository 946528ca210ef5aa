"""No false clearance and no physically meaningless input accepted: each answer against a reference (the exact
frequency-domain solution, computed here, or docs/benchmarks.md), each refusal one line naming the field."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from hostile_support import copy_case, fingerprint, one_error_line

from omase.stability.frequency_domain import FDSystem, exact_flutter


def _exact_q_f(case_path):
    from omase.case import load_case

    case = load_case(case_path)
    return exact_flutter(FDSystem.from_case(case), 1e6).q_f


def test_a_range_too_short_to_show_the_flutter_margin_does_not_clear(tmp_path, run):
    """HP-1 at V = 200 m/s flutters at 30078 Pa (exact, fixed V); with q_max = 25 kPa < (1 + 0.44) 24 kPa no flutter is
    found, which cannot show FM >= 0.44: before, 'FM > 0.042 ... ok' and 'meets the margin requirements'."""
    case = copy_case(tmp_path, "hp1")
    status, out, _ = run(["analyse", case, "--q-max", "25000", "--q-design", "24000"])
    assert status == 3
    assert "NOT cleared" in out and "cannot show the flutter-margin requirement" in out
    assert _exact_q_f(case) == pytest.approx(30082.3, rel=1e-4)  # the flutter point the range misses


@pytest.mark.parametrize("factor", [1e3, 1e5])
def test_a_long_q_range_still_finds_the_flutter_point(tmp_path, run, factor):
    """q_max = 1e3 (and 1e5) x q_f on the ASE section: before, 775941 Pa (1e8) or no flutter (1e10)."""
    case = copy_case(tmp_path)
    q_exact = _exact_q_f(case)
    status, out, _ = run(["flutter", case, "--q-max", f"{factor * q_exact:.6g}", "--json"])
    js = json.loads(out)
    assert status == 0 and js["q_f"] == pytest.approx(q_exact, rel=1e-2) and js["verification"]["ok"]


def _edit_npz(path, **changes):
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    arrays.update(changes)
    np.savez(path, **arrays)


@pytest.mark.parametrize(
    "name, make, field",
    [
        ("indefinite Ms", lambda a: {"Ms": a["Ms"] * np.array([[1.0, 1.0], [1.0, -1.0]])}, "Ms"),
        ("negated Ks", lambda a: {"Ks": -a["Ks"]}, "Ks"),
        ("non-symmetric Ms", lambda a: {"Ms": a["Ms"] + np.array([[0.0, 1.0], [0.0, 0.0]]) * a["Ms"].max()}, "Ms"),
        ("zero Ms", lambda a: {"Ms": 0 * a["Ms"]}, "Ms"),
        ("boolean Ms", lambda a: {"Ms": np.array([[True, False], [False, True]])}, "Ms"),
        ("Ms x 1e300", lambda a: {"Ms": a["Ms"] * 1e300}, "Ms"),
        (
            "NaN in Qs",
            lambda a: {"Qs": np.where(np.arange(a["Qs"].size).reshape(a["Qs"].shape) == 5, np.nan, a["Qs"])},
            "Qs",
        ),
    ],
)
def test_meaningless_structure_or_tables_are_refused(tmp_path, run, name, make, field):
    case = copy_case(tmp_path)
    with np.load(tmp_path / "ase.npz") as d:
        arrays = {k: d[k] for k in d.files}
    _edit_npz(tmp_path / "ase.npz", **make(arrays))
    for cmd in (["analyse", case], ["flutter", case]):
        status, _, err = run(cmd)
        assert status == 2, name
        one_error_line(err, "ase.npz", field)


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda d: d["reference"].update(velocity=1e308), "reference.velocity"),
        (lambda d: d["control"]["actuators"][0].update(a=1e-300), "control.actuators[0].a"),
        (lambda d: d["control"]["actuators"][0].update(omega=1e300), "control.actuators[0].omega"),
        (lambda d: d["control"].update(gains=[[1e300]]), "control.gains"),
        (lambda d: d["analysis"].update(q_design=1e308), "analysis.q_design"),
        (lambda d: d["aerodynamics"].update(rfa={"method": "minimum-state", "auto": False, "lags": [1e300]}), "lags"),
        (lambda d: d["aerodynamics"].update(rfa={"method": "minimum-state", "auto": False, "n_lags": 200}), "n_lags"),
        (lambda d: d["aerodynamics"].update(rfa={"method": "minimum-state", "auto": False, "n_lags": 10**9}), "n_lags"),
    ],
)
def test_magnitudes_outside_the_documented_range_are_refused(tmp_path, run, edit, field):
    case = copy_case(tmp_path)
    data = yaml.safe_load(case.read_text())
    edit(data)
    case.write_text(yaml.safe_dump(data))
    status, _, err = run(["analyse", case])
    assert status == 2
    one_error_line(err, str(case), field)


def test_a_fit_range_with_too_few_points_is_refused(tmp_path, run):
    """k_max = 0.01 holds only k = 0 of the table: before, '0.000 % error' and 'FM 0.638 ok' (true 0.569)."""
    case = copy_case(tmp_path)
    data = yaml.safe_load(case.read_text())
    data["aerodynamics"]["rfa"] = {"method": "minimum-state", "auto": False, "n_lags": 4, "k_max": 0.01}
    case.write_text(yaml.safe_dump(data))
    status, _, err = run(["fit", case])
    assert status == 2
    one_error_line(err, "aerodynamics.rfa.k_max", "raise k_max")


def test_duplicate_yaml_keys_are_refused(tmp_path, run):
    case = copy_case(tmp_path)
    case.write_text(case.read_text() + "analysis: {q_design: 1.0, q_max: 2.0}\n")
    status, _, err = run(["flutter", case])
    assert status == 2
    one_error_line(err, str(case), "duplicate key")


def test_a_model_unstable_from_the_start_is_never_cleared(tmp_path, run):
    """G = -0.1 destabilises the pitch root below any airflow: the report lists the root and does not clear."""
    case = copy_case(tmp_path)
    data = yaml.safe_load(case.read_text())
    data["control"]["gains"] = [[-0.1]]
    case.write_text(yaml.safe_dump(data))
    status, out, _ = run(["analyse", case])
    assert status == 3 and "unstable already at the smallest q analysed" in out and "NOT cleared" in out
    status, out, _ = run(["flutter", case, "--json"])
    js = json.loads(out)
    assert js["unstable_at_start"] and not js["unstable_at_start"][0]["rigid_body"]


@pytest.mark.parametrize(
    "args, option",
    [
        (["rootlocus", "{case}", "--density", "-1"], "--density"),
        (["rootlocus", "{case}", "--density", "0"], "--density"),
        (["rootlocus", "{case}", "--n-q", "0"], "--n-q"),
        (["rootlocus", "{case}", "--n-q", "-5"], "--n-q"),
        (["rootlocus", "{case}", "--max-omega", "nan"], "--max-omega"),
        (["analyse", "{case}", "--max-omega", "-1"], "--max-omega"),
        (["flutter", "{case}", "--q-max", "-1"], "--q-max"),
        (["margins", "{case}", "--q-design", "1e308"], "--q-design"),
    ],
)
def test_bad_option_values_exit_2_naming_the_option(tmp_path, run, args, option):
    case = copy_case(tmp_path)
    before = fingerprint(tmp_path)
    status, _, err = run([a.format(case=case) for a in args])
    assert status == 2
    one_error_line(err, option)
    assert fingerprint(tmp_path) == before


@pytest.mark.parametrize(
    "args, option",
    [
        (["fit", "{case}", "--png", "/proc/x.png"], "--png"),
        (["rootlocus", "{case}", "-o", "/proc/omase/x.png"], "-o"),
        (["analyse", "{case}", "--report", "/proc/omase"], "--report"),
        (["rootlocus", "{case}", "-o", "{case}/x.png"], "-o"),
    ],
)
def test_unwritable_outputs_exit_2_before_anything_is_written(tmp_path, run, args, option):
    case = copy_case(tmp_path)
    before = fingerprint(tmp_path)
    status, _, err = run([a.format(case=case) for a in args])
    assert status == 2
    one_error_line(err, option)
    assert fingerprint(tmp_path) == before  # `fit --png /proc/x.png` used to store the fit and then fail


def test_a_text_file_named_as_npz_is_not_an_npz_archive(tmp_path, run):
    case = copy_case(tmp_path)
    (tmp_path / "ase.npz").write_text("root:x:0:0:root:/root:/bin/bash\n")
    status, _, err = run(["flutter", case])
    assert status == 2
    one_error_line(err, "ase.npz", "not an NPZ archive")


def test_an_alias_bomb_is_refused_at_once(tmp_path, run):
    """A 9-level YAML alias bomb in ``format:`` (~900 bytes): before, omase analyse grew by 40 MB/s."""
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, 10):
        prev = f"*a{i - 1}"
        lines.append(f"a{i}: &a{i} [{', '.join([prev] * 9)}]")
    case = tmp_path / "bomb.yaml"
    case.write_text("\n".join(lines) + "\nformat: *a9\n")
    status, _, err = run(["analyse", case])
    assert status == 2
    one_error_line(err, str(case), "aliases")


def test_a_bounded_message_for_a_huge_value(tmp_path, run):
    """A 6-level alias value within the budget, quoted in a message: the line stays short (before: 4.3 MB)."""
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, 6):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 6)}]")
    case = tmp_path / "wide.yaml"
    case.write_text("\n".join(lines[:3]) + "\nformat: *a2\n")
    status, _, err = run(["analyse", case])
    assert status == 2
    one_error_line(err, str(case))


def _section_with(tmp_path, **reference):
    case = copy_case(tmp_path)
    doc = yaml.safe_load(case.read_text())
    doc["reference"].update(reference)
    doc["control"]["gains"] = [[0.015]]
    case.write_text(yaml.safe_dump(doc))
    return case


def test_roots_beyond_the_tables_are_not_verified_and_never_cleared(tmp_path, run):
    """Semichord 100 m puts the section's structural roots above the tables (in vacuo k = omega b / V above
    k_max = 2, computed here from Ms, Ks): the exact check covers omega <= 6 rad/s and sees none of them.
    Before, 'CLEARED ... verified', exit 0."""
    case = _section_with(tmp_path, semichord=100.0)
    with np.load(case.with_suffix(".npz")) as d:
        from scipy.linalg import eigh

        k_vac = np.sqrt(eigh(d["Ks"], d["Ms"], eigvals_only=True)) * 100.0 / 300.0
        assert k_vac.max() > d["k"].max()  # the premise: a structural mode beyond the tables
    status, out, err = run(["analyse", case])
    assert status == 3 and "NOT cleared" in out and "CLEARED" not in out.replace("NOT cleared", "")
    assert any("beyond the tabulated reduced frequencies" in e for e in err)
    status, out, _ = run(["flutter", case, "--json"])
    v = json.loads(out)["verification"]
    assert not v["ok"] and v["beyond_tables"] and all(r["k"] > 2.0 for r in v["beyond_tables"])


def test_a_matched_point_whose_speed_puts_every_root_beyond_the_tables_is_not_verified(tmp_path, run):
    """--density 1e4 kg/m^3: V_max = 5.5 m/s, the oscillatory roots at k = 2.0-79 (before, at 1e30: 'verified')."""
    case = copy_case(tmp_path)
    status, out, _ = run(["flutter", case, "--density", "1e4", "--json"])
    v = json.loads(out)["verification"]
    assert status == 0 and not v["ok"] and min(r["k"] for r in v["beyond_tables"]) > 2.0


@pytest.mark.parametrize("where", ["option", "case"])
def test_a_density_denser_than_any_fluid_is_refused(tmp_path, run, where):
    """1e30 kg/m^3 (a unit slip): before, a 100 s exact sweep at V_max = 5e-13 m/s and 'verified'."""
    case = copy_case(tmp_path)
    if where == "case":
        doc = yaml.safe_load(case.read_text())
        doc["analysis"]["density"] = 1e30
        case.write_text(yaml.safe_dump(doc))
        status, _, err = run(["flutter", case])
        one_error_line(err, "analysis.density", "denser than any fluid")
    else:
        status, _, err = run(["flutter", case, "--density", "1e30"])
        one_error_line(err, "--density", "denser than any fluid")
    assert status == 2


def test_an_integer_of_400_digits_is_refused(tmp_path, run):
    case = copy_case(tmp_path)
    doc = yaml.safe_load(case.read_text())
    doc["analysis"]["q_max"] = 10**400
    case.write_text(yaml.safe_dump(doc))
    status, _, err = run(["analyse", case])
    assert status == 2
    one_error_line(err, "analysis.q_max", "401 digits")  # 10**400 has 401
