"""The committed case reports are what their commands write today.

``omase analyse CASE --report DIR`` rerun into a scratch folder gives each committed report's markdown line for line,
its numbers within their printed digits (the rule of ``cases/afw_like/compare_designs.py``: another CPU or BLAS may
move a last digit, nothing more). A report left behind by a change of the code fails here: the typical-section
reports had gone without the "lowest instability" row and the exact-value wording of the clearance line for several
stops before anyone saw it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from omase.cli import main as cli
from omase_test_support import ROOT, load_script

REPORTS = [
    ("typical_section/hp1.yaml", "typical_section"),
    ("typical_section/karpel3.yaml", "typical_section"),
    ("typical_section/ase.yaml", "typical_section"),
    ("goland/goland.yaml", "goland"),
]


def _lines(path: Path) -> list[str]:
    """The report's lines but the one naming the command and folder it was written with."""
    return [x for x in path.read_text().splitlines() if not x.startswith("Written by `omase analyse")]


@pytest.mark.parametrize("case, folder", REPORTS)
def test_the_committed_case_report_is_what_omase_analyse_writes_today(case, folder, tmp_path):
    cmp = load_script(ROOT / "cases" / "afw_like" / "compare_designs.py", "afw_like_compare_designs")
    assert cli(["analyse", str(ROOT / "cases" / case), "--report", str(tmp_path)]) in (0, 3)  # 3: not cleared
    name = Path(case).stem + ".md"
    new, ref = _lines(tmp_path / name), _lines(ROOT / "reports" / folder / name)
    assert len(new) == len(ref), f"reports/{folder}/{name}: {len(ref)} lines, omase analyse writes {len(new)}"
    diffs: list[str] = []
    for i, (a, b) in enumerate(zip(new, ref), 1):
        cmp._text(a, b, f"reports/{folder}/{name} line {i}", 1e-6, 1e-9, diffs)
    assert not diffs, "\n".join(diffs[:10])
