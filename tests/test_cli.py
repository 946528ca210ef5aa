"""Command line per docs/conventions.md: JSON contracts, exit statuses, pictures, stored fits."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from omase.cli import main
from omase_test_support import CASES


@pytest.fixture
def workdir(tmp_path):
    for name in ("hp1", "ase"):
        for suffix in (".yaml", ".npz", ".rfa.npz"):
            shutil.copy(CASES / f"{name}{suffix}", tmp_path / f"{name}{suffix}")
    return tmp_path


def run(capsys, args):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_flutter_json_contract(workdir, capsys, ase_exact):
    from omase.stability.frequency_domain import exact_flutter

    code, out, err = run(capsys, ["flutter", str(workdir / "ase.yaml"), "--json"])
    assert code == 0 and err == ""
    js = json.loads(out)
    keys = {"q_f", "omega_f", "k_f", "mode", "divergence_q", "lowest_instability", "crossings", "unstable_at_start"}
    keys |= {"verification"}
    assert set(js) == keys
    v = js["verification"]
    spec = {"method", "ok", "tolerance", "q_f_exact", "omega_f_exact", "V_f_exact"}
    spec |= {"q_f_error", "omega_f_error"}
    assert spec | {"missed", "loops"} <= set(v) and v["ok"] and v["missed"] == []
    assert v["tolerance"] == {"q_f": 0.01, "omega_f": 0.01, "gm_db": 0.5, "pm_deg": 2.0}  # CONVENTIONS defaults
    # The tabulated Q(ik) of the case is Theodorsen's at the table's k: its exact answer is the analytic one's.
    assert v["q_f_exact"] == pytest.approx(exact_flutter(ase_exact, 3e5).q_f, rel=1e-4)
    assert v["q_f_error"] == pytest.approx(js["q_f"] / v["q_f_exact"] - 1, rel=1e-12)
    assert isinstance(js["q_f"], float) and isinstance(js["mode"], int)
    assert js["k_f"] == pytest.approx(js["omega_f"] * 1.0 / 300.0)
    assert all(set(c) == {"q", "omega", "direction"} for c in js["crossings"])
    assert js["crossings"][0]["direction"] == "unstable"


def test_flutter_matched_point_adds_V_f(workdir, capsys):
    code, out, _ = run(capsys, ["flutter", str(workdir / "hp1.yaml"), "--density", "1.225", "--json"])
    js = json.loads(out)
    keys = {"q_f", "omega_f", "k_f", "mode", "divergence_q", "lowest_instability", "crossings", "V_f"}
    keys |= {"unstable_at_start", "verification"}
    assert code == 0 and set(js) == keys
    # docs/benchmarks.md section 1: U_F / (b w_theta) = 2.1839 (b = 1 m, w_theta = 100 rad/s).
    assert js["verification"]["ok"] and js["verification"]["V_f_exact"] == pytest.approx(218.39, abs=0.01)
    assert js["q_f"] == pytest.approx(0.5 * 1.225 * js["V_f"] ** 2, rel=1e-9)
    assert js["k_f"] == pytest.approx(js["omega_f"] * 1.0 / js["V_f"], rel=1e-12)


def test_no_flutter_is_null_not_an_error(workdir, capsys):
    code, out, _ = run(capsys, ["flutter", str(workdir / "hp1.yaml"), "--q-max", "20000", "--json"])
    assert code == 0 and json.loads(out)["q_f"] is None
    code, out, _ = run(capsys, ["flutter", str(workdir / "hp1.yaml"), "--q-max", "20000"])
    assert "no flutter below q_max" in out


def test_human_tables_carry_units(workdir, capsys):
    code, out, _ = run(capsys, ["flutter", str(workdir / "ase.yaml")])
    assert code == 0 and " Pa" in out and "rad/s" in out and "direction" in out
    code, out, _ = run(capsys, ["margins", str(workdir / "ase.yaml")])
    assert code == 0 and "GM+ [dB]" in out and "PM- [deg]" in out


def test_margins_and_sensitivities_json(workdir, capsys, ase_exact):
    from omase.analysis import model_of
    from omase.case import load_case
    from omase.stability.flutter import flutter
    from omase.stability.frequency_domain import exact_margins

    code, out, _ = run(capsys, ["margins", str(workdir / "ase.yaml"), "--json"])
    js = json.loads(out)
    assert code == 0 and js["q_design"] == 40000.0 and len(js["loops"]) == 1
    # The exact broken-loop GM+ of Theodorsen's Q(ik), computed here: seen 1e-5 dB off.
    assert js["loops"][0]["gm_pos_db"] == pytest.approx(exact_margins(ase_exact, 4e4, 0, 0)["gm_pos"][0], abs=2e-3)
    code, out, _ = run(capsys, ["sensitivities", str(workdir / "ase.yaml"), "--json"])
    js = json.loads(out)
    assert code == 0 and {"q_f", "omega_f", "d"} <= set(js)
    assert {"q_f", "omega_f", "gm_pos_db[0,0]", "pm_pos_deg[0,0]", "pm_neg_deg[0,0]", "disk_alpha[0,0]"} == set(js["d"])
    names = set(js["d"]["q_f"])
    assert {
        "G[0,0]",
        "actuator[flap].a",
        "actuator[flap].omega",
        "actuator[flap].zeta",
        "struct[Ms[0,0]]",
        "struct[Ks[1,1]]",
        "struct[Mc[0,0]]",
        "sensor[pitch_rate].c[1]",
    } <= names
    assert "q_design" in js["d"]["gm_pos_db[0,0]"]
    # dq_f/dG against central differences of the full solver on the case's model (its stored fit).
    case = load_case(workdir / "ase.yaml")
    m = model_of(case)
    h, G = 1e-6, m.G
    fd = (flutter(m, case.q_max, G=G + h).q_f - flutter(m, case.q_max, G=G - h).q_f) / (2 * h)
    assert js["d"]["q_f"]["G[0,0]"] == pytest.approx(fd, rel=1e-5)


def test_fit_stores_the_fit_and_a_picture(workdir, capsys):
    (workdir / "ase.rfa.npz").unlink()
    code, out, err = run(capsys, ["flutter", str(workdir / "ase.yaml"), "--json"])
    assert code == 0 and "no stored RFA fit" in err  # never silent
    code, out, _ = run(capsys, ["fit", str(workdir / "ase.yaml"), "--json"])
    js = json.loads(out)
    assert code == 0 and (workdir / "ase.rfa.npz").is_file()
    assert (workdir / "ase.rfa.png").stat().st_size > 10_000
    assert len(js["error"]) == 2 and len(js["error"][0]) == 3 and js["n_states"] == 4
    code, out, err = run(capsys, ["flutter", str(workdir / "ase.yaml"), "--json"])
    assert code == 0 and err == ""
    code, out, _ = run(capsys, ["fit", str(workdir / "ase.yaml")])
    assert "error per term" in out and "%" in out


def test_rootlocus_writes_pictures(workdir, capsys):
    png, vg = workdir / "rl.png", workdir / "vg.png"
    code, out, _ = run(capsys, ["rootlocus", str(workdir / "ase.yaml"), "-o", str(png), "--vg", str(vg)])
    assert code == 0 and png.stat().st_size > 20_000 and vg.stat().st_size > 20_000
    assert "q_f" in out


def test_console_script_exit_statuses(workdir):
    exe = [sys.executable, "-m", "omase.cli"]
    ok = subprocess.run(exe + ["flutter", str(workdir / "ase.yaml"), "--json"], capture_output=True, text=True)
    assert ok.returncode == 0 and json.loads(ok.stdout)["q_f"] > 0
    bad = subprocess.run(exe + ["flutter", str(workdir / "missing.yaml")], capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "missing.yaml" in bad.stderr
    usage = subprocess.run(exe + ["nonsense"], capture_output=True, text=True)
    assert usage.returncode == 2


def test_analyse_summarises_clearance_and_writes_a_report(workdir, capsys):
    rep = workdir / "report"
    code, out, _ = run(capsys, ["analyse", str(workdir / "ase.yaml"), "--report", str(rep)])
    # The ASE section misses the 6 dB gain margin (exact broken loop: 5.41 dB): not cleared, exit 3.
    assert code == 3
    assert "flutter margin FM" in out and "GM+" in out and "NOT cleared: GM+ of flap <- pitch_rate" in out
    md = (rep / "ase.md").read_text()
    assert "| q_f |" in md and "![root loci](ase-rootlocus.png)" in md
    assert (rep / "ase-rootlocus.png").stat().st_size > 20_000 and (rep / "ase-damping.png").stat().st_size > 20_000
    code, out, _ = run(capsys, ["analyse", str(workdir / "hp1.yaml")])
    assert code == 0 and "q_f" in out  # open loop, no q_design: flutter only


def test_design_without_a_study_is_a_one_line_error(tmp_path, capsys):
    from omase.cli import main

    assert main(["design", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "design.py" in err[0] and str(tmp_path) in err[0]
