"""The code base is ruff clean (the project's standard)."""

from __future__ import annotations

import shutil
import subprocess

from omase_test_support import ROOT


def test_ruff_clean():
    ruff = shutil.which("ruff")
    assert ruff is not None, "ruff is not installed (it comes with the test extra: pip install '.[test]')"
    res = subprocess.run([ruff, "check", "omase", "tests", "cases"], cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
