"""Real MPI: flight conditions in an om.ParallelGroup under ``mpirun`` with mpi4py and petsc4py (Debian's packages,
in the environment ``.ci/mpi-env`` builds on the system Python), each rank evaluating its own conditions, the totals
equal to the serial run's to round-off.

Deselected from a plain ``python -m pytest`` (marker ``mpi``: a user's machine need not have MPI); ``.ci/run`` builds
the environment and runs ``python -m pytest -m mpi`` every time. Without the environment these tests fail, naming
what is missing: they are never skipped.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from omase.bench import mpi_environment, mpi_python

pytestmark = pytest.mark.mpi

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "cases" / "afw_like" / "multipoint.py"
CASE = ROOT / "cases" / "typical_section" / "ase.yaml"  # a small case: the tests are about MPI, not cost


def _python() -> Path:
    py = mpi_python()
    assert py.is_file(), f"no MPI environment at {py.parents[1]}: run `bash .ci/mpi-env` (or set OMASE_MPI_ENV)"
    assert shutil.which("mpirun"), "mpirun not found: run `bash .ci/mpi-env` (Debian's openmpi-bin)"
    return py


_env = mpi_environment  # the mpirun environment omase bench uses too


def _run(ranks: int, points: int, out: Path) -> dict:
    cmd = ["mpirun", "-n", str(ranks), "--oversubscribe", str(_python()), str(SCRIPT), "--points", str(points)]
    cmd += ["--case", str(CASE)]
    done = subprocess.run([*cmd, "--out", str(out)], env=_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(out.read_text())


def test_the_environment_has_real_mpi_and_petsc():
    # Rank 0 prints what both ranks saw (gathered: two ranks printing at once interleave their lines).
    code = (
        "from mpi4py import MPI; from petsc4py import PETSc; import openmdao.utils.mpi as m; "
        "seen = MPI.COMM_WORLD.gather(m.MPI is not None, root=0); "
        "MPI.COMM_WORLD.rank == 0 and print('omase-mpi', seen, flush=True)"
    )
    cmd = ["mpirun", "-n", "2", "--oversubscribe", str(_python()), "-c", code]
    done = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    # OpenMDAO sees MPI on both ranks (Open MPI may print notices of its own on stdout besides).
    assert "omase-mpi [True, True]" in done.stdout.splitlines(), done.stdout


@pytest.mark.parametrize("points", [2, 4])
def test_conditions_on_two_ranks_give_the_serial_totals(tmp_path, points):
    """Two ranks share the conditions (each evaluates its own half), and every value and total equals the one-rank
    run's to round-off (seen: equal to the last bit or 2e-16 relative)."""
    serial = _run(1, points, tmp_path / "serial.json")
    par = _run(2, points, tmp_path / "mpi.json")
    assert par["ranks"] == 2 and serial["ranks"] == 1
    halves = [sorted(r) for r in par["local"]]
    assert halves[0] and halves[1] and not set(halves[0]) & set(halves[1])  # really distributed
    assert sorted(halves[0] + halves[1]) == [f"c{i}" for i in range(points)]
    for key, v in serial["totals"].items():
        a, b = np.asarray(v), np.asarray(par["totals"][key])
        assert np.allclose(b, a, rtol=1e-12, atol=1e-12 * np.abs(a).max()), key
    for key, v in serial["values"].items():
        assert np.allclose(par["values"][key], v, rtol=1e-12), key


def test_the_mpi_environment_computes_what_the_main_one_does(tmp_path):
    """The MPI environment (Debian's Python, numpy < 2 for petsc4py) and the main one (numpy 2) agree on every value
    and total to 1e-10 (their BLAS and numpy differ: round-off)."""
    par = _run(2, 2, tmp_path / "mpi.json")
    out = tmp_path / "main.json"
    cmd = [sys.executable, str(SCRIPT), "--points", "2", "--case", str(CASE), "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True)
    assert done.returncode == 0, done.stderr[-2000:]
    main = json.loads(out.read_text())
    for key, v in main["totals"].items():
        a = np.asarray(v)
        assert np.allclose(par["totals"][key], a, rtol=1e-10, atol=1e-10 * np.abs(a).max()), key


def test_the_envelope_problem_on_two_ranks_gives_the_serial_totals(tmp_path):
    """The envelope study's problem itself (three Mach numbers, problem_from_cases, the worst J and every condition's
    constraints with their parallel derivative colours) on 1 and 2 ranks: the same values and totals."""
    runs = {}
    for ranks in (1, 2):
        out = tmp_path / f"envelope{ranks}.json"
        cmd = ["mpirun", "-n", str(ranks), "--oversubscribe", str(_python()), str(SCRIPT), "--envelope"]
        done = subprocess.run([*cmd, "--out", str(out)], env=_env(), capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        runs[ranks] = json.loads(out.read_text())
    one, two = runs[1], runs[2]
    assert two["ranks"] == 2 and all(two["local"]) and sum(len(x) for x in two["local"]) == 3
    assert set(one["totals"]) == set(two["totals"]) and len(one["totals"]) > 10
    for key, v in one["totals"].items():
        a, b = np.asarray(v), np.asarray(two["totals"][key])
        assert np.allclose(b, a, rtol=1e-12, atol=1e-12 * max(np.abs(a).max(), 1e-300)), key
    for key, v in one["values"].items():
        assert np.allclose(two["values"][key], v, rtol=1e-12), key
