"""Helpers of the hostile-input suite: a scratch copy of a case, fingerprints of every file in a folder (to show
that nothing changed), and the check of a refusal's one-line message."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

from omase_test_support import ROOT

SECTION = ROOT / "cases" / "typical_section"


def copy_case(folder: Path, name: str = "ase") -> Path:
    for suffix in (".yaml", ".npz", ".rfa.npz"):
        shutil.copy(SECTION / f"{name}{suffix}", folder / f"{name}{suffix}")
    return folder / f"{name}.yaml"


def fingerprint(folder: Path) -> dict[str, str]:
    """Name -> sha256 of every file below ``folder`` (hidden ones included)."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def one_error_line(err: list[str], *words: str) -> str:
    """The single stderr line of a refused input, which names every one of ``words``."""
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith("omase: error: "), line
    for w in words:
        assert w in line, (w, line)
    assert len(line) < 600
    return line
