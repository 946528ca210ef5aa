"""A command never destroys what the user has: outputs that would overwrite an input are refused, a failed import
leaves the old case, a report folder omase did not write is refused, stale temporaries are cleaned, a stored fit
edited by hand is refused, and a write killed half-way leaves the old file or the new one."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from hostile_support import copy_case, fingerprint, one_error_line

from omase_test_support import ROOT

BAH = ROOT / "cases" / "bah" / "nastran"


@pytest.mark.parametrize("target", ["../../x/notes.npz", "/tmp/elsewhere.npz", "ase.yaml", "ase.npz", "notes.txt"])
def test_the_stored_fit_stays_beside_the_case(tmp_path, run, target):
    case = copy_case(tmp_path)
    data = yaml.safe_load(case.read_text())
    data["aerodynamics"]["rfa"]["fit"] = target
    case.write_text(yaml.safe_dump(data))
    before = fingerprint(tmp_path)
    status, _, err = run(["fit", case])
    assert status == 2
    one_error_line(err, str(case), "aerodynamics.rfa.fit")
    assert fingerprint(tmp_path) == before and not (tmp_path.parent / "x").exists()


@pytest.mark.parametrize(
    "args, option",
    [
        (["fit", "{case}", "--png", "{dir}/ase.yaml"], "--png"),
        (["fit", "{case}", "--png", "{dir}/ase.npz"], "--png"),
        (["fit", "{case}", "--png", "{dir}/ase.rfa.npz"], "--png"),
        (["rootlocus", "{case}", "-o", "{dir}/ase.yaml"], "-o"),
        (["rootlocus", "{case}", "--vg", "{dir}/ase.npz"], "--vg"),
        (["analyse", "{case}", "--report", "{dir}"], "--report"),
    ],
)
def test_an_output_that_is_an_input_is_refused(tmp_path, run, args, option):
    case = copy_case(tmp_path)
    if option == "--report":  # the report's own name would be ase.md beside ase.yaml: make it collide
        (tmp_path / "ase.md").symlink_to(case)
    before = fingerprint(tmp_path)
    status, _, err = run([a.format(case=case, dir=tmp_path) for a in args])
    assert status == 2
    one_error_line(err, option)
    assert fingerprint(tmp_path) == before


def _import(out, *extra):
    files = ["--op4", str(BAH / "bah_plane_qhh.op4"), "--f06", str(BAH / "bah_plane_qhh.f06")]
    return ["import-nastran", str(BAH / "bah_plane_qhh.bdf"), *files, "--mach", "0.2", *extra, "-o", str(out)]


def test_import_onto_its_own_deck_is_refused(tmp_path, run):
    for f in BAH.iterdir():
        shutil.copy(f, tmp_path / f.name)
    deck = tmp_path / "bah_plane_qhh.bdf"
    before = fingerprint(tmp_path)
    files = ["--op4", str(tmp_path / "bah_plane_qhh.op4"), "--f06", str(tmp_path / "bah_plane_qhh.f06")]
    status, _, err = run(["import-nastran", deck, *files, "--mach", "0.2", "-o", deck])
    assert status == 2
    one_error_line(err, "-o", "input")
    assert fingerprint(tmp_path) == before


@pytest.mark.parametrize(
    "extra, option",
    [(["--n-lags", "0"], "--n-lags"), (["--k-max", "-1"], "--k-max"), (["--exact-k", "0.333"], "exact_k")],
)
def test_a_failed_import_leaves_the_good_case(tmp_path, run, extra, option):
    good = tmp_path / "good.yaml"
    assert run(_import(good))[0] == 0
    before = fingerprint(tmp_path)
    status, _, err = run(_import(good, *extra))
    assert status == 2
    one_error_line(err, option)
    assert fingerprint(tmp_path) == before


def test_design_refuses_a_folder_it_did_not_write(tmp_path):
    (tmp_path / "README.md").write_text("my notes\n")
    (tmp_path / "start.md").write_text("mine\n")
    (tmp_path / "histories").mkdir()
    before = fingerprint(tmp_path)
    r = subprocess.run(
        [sys.executable, "-m", "omase.cli", "design", "--out", str(tmp_path), "--quick"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert r.returncode == 2 and "--force" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert fingerprint(tmp_path) == before


def test_stale_temporaries_of_a_killed_write_are_cleaned(tmp_path, run):
    case = copy_case(tmp_path)
    out = tmp_path / "pictures"
    out.mkdir()
    stale = out / ".rl.png.abc123.omase.tmp"
    stale.write_bytes(b"")
    old = time.time() - 7200
    os.utime(stale, (old, old))
    fresh = out / ".other.png.def456.omase.tmp"  # a write under way in another process: left alone
    fresh.write_bytes(b"")
    status, _, _ = run(["rootlocus", case, "-o", out / "rl.png"])
    assert status == 0 and (out / "rl.png").is_file()
    assert not stale.exists() and fresh.exists()


def test_an_edited_fit_is_refused(tmp_path, run):
    """A0 doubled, hashes kept: the fit's own hash no longer matches (before: q_f = 22033 Pa instead of 62750)."""
    case = copy_case(tmp_path)
    fit = tmp_path / "ase.rfa.npz"
    with np.load(fit) as d:
        arrays = {k: d[k] for k in d.files}
    arrays["A0"] = 2 * arrays["A0"]
    np.savez(fit, **arrays)
    status, _, err = run(["flutter", case])
    assert status == 2
    one_error_line(err, "ase.rfa.npz", "fit_hash", "rerun `omase fit`")


WRITER = """
import sys, numpy as np
from omase.outputs import save_npz_atomic
target, value = sys.argv[1], float(sys.argv[2])
while True:
    save_npz_atomic(target, x=np.full(400_000, value))
"""


def _valid(target) -> float:
    with np.load(target) as d:
        x = d["x"]
    assert x.size == 400_000 and np.all(x == x[0])
    return float(x[0])


def test_a_write_killed_at_random_points_leaves_the_old_or_the_new_file(tmp_path):
    target = tmp_path / "out.npz"
    np.savez(target, x=np.full(400_000, 0.0))
    rng = np.random.default_rng(0)
    for trial in range(6):
        p = subprocess.Popen([sys.executable, "-c", WRITER, str(target), str(trial + 1.0)], cwd=ROOT)
        time.sleep(0.3 + rng.uniform(0, 0.4))
        p.send_signal(signal.SIGKILL)
        p.wait()
        assert _valid(target) in (0.0, *range(1, trial + 2))  # a whole file, old or new, never a partial one


def test_concurrent_writers_leave_one_whole_file(tmp_path):
    target = tmp_path / "out.npz"
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(target), str(v)], cwd=ROOT) for v in (1.0, 2.0, 3.0)]
    time.sleep(1.5)
    for p in procs:
        p.send_signal(signal.SIGKILL)
        p.wait()
    assert _valid(target) in (1.0, 2.0, 3.0)
    leftovers = [f for f in tmp_path.iterdir() if f.name != "out.npz"]
    assert all(f.name.endswith(".omase.tmp") for f in leftovers)  # only temporaries of killed writes, cleaned later
