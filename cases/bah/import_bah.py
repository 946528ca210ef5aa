"""Import the BAH wing SOL 145 run (../shared/data/nastran/bah_plane, public pyNastran example) as a case.

    python cases/bah/import_bah.py [DATA_DIR]

Writes ``bah.yaml`` (+ ``bah.npz``, ``bah.rfa.npz``) here with ``omase import-nastran`` at Mach 0.2,
a 6-lag minimum-state fit up to k = 2, exact at k = 0.1 (the flutter region). The imported case is
committed, so analyses run without the NASTRAN files.
"""

from __future__ import annotations

import sys
from pathlib import Path

from omase.cli import main as omase

HERE = Path(__file__).resolve().parent
DEFAULT = HERE.parents[2] / "shared" / "data" / "nastran" / "bah_plane"


def main(argv: list[str]) -> int:
    data = Path(argv[0]) if argv else DEFAULT
    if not (data / "bah_plane_qhh.op4").is_file():
        print(f"no BAH run in {data} (the committed bah.yaml stays as it is)", file=sys.stderr)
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
            "--exact-k",
            "0.1",
            "-o",
            str(HERE / "bah.yaml"),
        ]
    )


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
