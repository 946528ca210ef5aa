"""Import the BAH wing SOL 145 run (cases/bah/nastran, pyNastran's public example) as a case.

    python cases/bah/import_bah.py [DATA_DIR]

Writes ``bah.yaml`` (+ ``bah.npz``, ``bah.rfa.npz``) here with ``omase import-nastran`` at Mach 0.2 and
its default, automatic fit (verified against the exact solution of the QHH). The imported case is
committed, so analyses run without the NASTRAN files.
"""

from __future__ import annotations

import sys
from pathlib import Path

from omase.cli import main as omase

HERE = Path(__file__).resolve().parent
DEFAULT = HERE / "nastran"


def main(argv: list[str]) -> int:
    data = Path(argv[0]) if argv else DEFAULT
    if not (data / "bah_plane_qhh.op4").is_file():
        print(f"no BAH run in {data} (bah_plane_qhh.op4 missing)", file=sys.stderr)
        return 2
    return omase(
        [
            "import-nastran",
            str(data / "bah_plane_qhh.bdf"),
            "--op4",
            str(data / "bah_plane_qhh.op4"),
            "--f06",
            str(data / "bah_plane_qhh.f06"),
            "--mach",
            "0.2",
            "-o",
            str(HERE / "bah.yaml"),
        ]
    )


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
