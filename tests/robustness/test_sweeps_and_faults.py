"""Sweeps keep what they computed (a killed worker loses only its condition; --resume finishes the rest), specs are
validated before anything runs, and faults give one line and the right exit status: a closed pipe, NaN through
OpenMDAO's set_val, bad executor settings."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import openmdao.api as om
import pytest
from hostile_support import SECTION, fingerprint, one_error_line

from omase_test_support import ROOT

SPEC = """format: omase-sweep/1
cases: [{case}]
q_design: [30000.0, 40000.0]
gains:
  nominal: null
  half: {{scale: 0.5}}
executor: {{kind: {kind}, workers: 2}}
output: sweep.csv
"""


def _spec(tmp_path, kind="process", text=None):
    p = tmp_path / "spec.yaml"
    p.write_text(text if text is not None else SPEC.format(case=SECTION / "ase.yaml", kind=kind))
    return p


@pytest.mark.parametrize(
    "edit, field",
    [
        (("q_design: [30000.0, 40000.0]", "q_desing: [30000.0]"), "q_desing"),
        (("executor:", "executer:"), "executer"),
        (("q_design: [30000.0, 40000.0]", "q_design: [true]"), "q_design[0]"),
        (("workers: 2", "workers: true"), "executor.workers"),
        (("output: sweep.csv", "output: sweep.csv\nrequirements: {FM: .nan}"), "requirements.FM"),
        (("{scale: 0.5}", "{scale: .nan}"), "gains.half.scale"),
        (("output: sweep.csv", "output: sweep.csv\nplot: table.txt"), "plot"),
        (("executor: {kind: process, workers: 2}", "executor: [process]"), "executor"),
        (("nominal: null", "nominal: {G: [[1, 2], [3]]}"), "gains.nominal.G"),
    ],
)
def test_a_bad_spec_is_refused_before_anything_runs(tmp_path, run, edit, field):
    p = _spec(tmp_path)
    p.write_text(p.read_text().replace(*edit))
    before = fingerprint(tmp_path)
    status, out, err = run(["sweep", p, "--json"])
    assert status == 2 and out == ""  # stdout stays clean: nothing is not JSON there
    one_error_line(err, str(p), field)
    assert fingerprint(tmp_path) == before


def test_a_gain_matrix_alias_bomb_is_refused(tmp_path, run):
    """381 bytes of `gains: {g: {G: *i}}` used to allocate 2.9 GiB."""
    text = SPEC.format(case=SECTION / "ase.yaml", kind="serial")
    bomb = ["x: &a [1, 1, 1, 1, 1, 1, 1, 1]"]
    for i, name in enumerate("bcdefgh"):
        bomb.append(f"x{i}: &{name} [{', '.join(['*' + 'abcdefg'[i]] * 8)}]")
    p = _spec(tmp_path, text="\n".join(bomb) + "\n" + text.replace("half: {scale: 0.5}", "half: {G: *h}"))
    status, _, err = run(["sweep", p])
    assert status == 2
    one_error_line(err, str(p), "aliases")


DIE = """
import os, sys
import omase.sweep as sw
real = sw.run_task

def dying(task):
    if task.gains == "half" and task.q_design == 40000.0 and os.environ.get("OMASE_TEST_DIE") == "1":
        os.kill(os.getpid(), 9)  # the worker is killed mid-sweep
    return real(task)

sw.run_task = dying
from omase.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_killed_worker_loses_only_its_condition_and_resume_finishes(tmp_path):
    p = _spec(tmp_path)
    env = dict(os.environ, OMASE_TEST_DIE="1", OPENMDAO_REPORTS="0", MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "-c", DIE, "sweep", str(p)], capture_output=True, text=True, env=env, cwd=ROOT)
    assert r.returncode == 3, r.stderr  # failed conditions: exit 3 with the count
    assert "failed" in r.stderr and "internal error" not in r.stderr + r.stdout
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert len(rows) == 4
    lost = [row for row in rows if row["error"]]
    assert lost and all("worker process died" in row["error"] for row in lost)
    assert any(not row["error"] for row in rows)  # what completed was kept
    env["OMASE_TEST_DIE"] = "0"
    r = subprocess.run(
        [sys.executable, "-c", DIE, "sweep", str(p), "--resume"], capture_output=True, text=True, env=env, cwd=ROOT
    )
    rows2 = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert len(rows2) == 4 and not any(row["error"] for row in rows2), r.stderr
    kept = {(row["q_design"], row["gains"]): row["q_f"] for row in rows if not row["error"]}
    assert all(
        row["q_f"] == kept[(row["q_design"], row["gains"])] for row in rows2 if (row["q_design"], row["gains"]) in kept
    )


def test_a_closed_pipe_ends_quietly(tmp_path):
    case = SECTION / "ase.yaml"
    r = subprocess.run(
        f"{sys.executable} -m omase.cli flutter {case} | head -1",
        shell=True,
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=dict(os.environ, OPENMDAO_REPORTS="0"),
    )
    assert r.returncode == 0 and "internal error" not in r.stderr and "BrokenPipe" not in r.stderr
    assert r.stdout.count("\n") == 1


@pytest.mark.parametrize(
    "name, value, what",
    [("G", np.array([[np.nan]]), "'G'"), ("q_design", 0.0, "'q_design'"), ("q_design", -5.0, "'q_design'")],
)
def test_openmdao_inputs_that_cannot_be_analysed_raise_an_analysis_error_naming_them(name, value, what):
    from omase.om import problem_from_case

    p = problem_from_case(SECTION / "ase.yaml")
    p.set_val(name, value)
    with pytest.raises(om.AnalysisError, match=what):
        p.run_model()


def test_json_stdout_stays_json_on_an_error(tmp_path, run):
    p = _spec(tmp_path)
    p.write_text(p.read_text().replace("{scale: 0.5}", "{scale: .nan}"))
    status, out, _ = run(["sweep", p, "--json"])
    assert status == 2 and out == ""
    status, out, _ = run(["sweep", _spec(tmp_path, kind="serial"), "--json"])
    assert json.loads(out)["rows"] and status in (0, 3)
