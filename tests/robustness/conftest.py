"""Fixtures of the hostile-input suite (helpers in hostile_support.py, a uniquely named module)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from omase.cli import main  # noqa: E402


@pytest.fixture
def run(capsys):
    """``run(args) -> (status, stdout, stderr lines)`` of the omase command line, in this process."""

    def _run(args):
        status = main([str(a) for a in args])
        out = capsys.readouterr()
        return status, out.out, [line for line in out.err.splitlines() if line.strip()]

    return _run
