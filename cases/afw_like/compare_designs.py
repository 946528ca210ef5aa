"""Compare two ``designs.json`` of ``omase design``: the same designs, verdicts and numbers within a tolerance.

    python cases/afw_like/compare_designs.py NEW/designs.json reports/afw_like/designs.json [--rtol 5e-4]

Another CPU or BLAS sums in another order, so two machines never agree bit for bit; what they must agree on is
every discrete outcome (the designs, verified / cleared / converged, the kind of the lowest instability, which
margins exist, the active constraints) and every number to within ``rtol`` of its size (``atol`` where a number is
zero or near it: a gain held at 0, a margin's frequency). Numbers inside text (the reasons a design is not
cleared) are compared the same way; residuals that are round-off by construction (a converged KKT residual) are
not compared. Exit 0 when the two agree, 1 with one line per difference otherwise, 2 on a missing or unreadable
file.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
ROUND_OFF = {"kkt", "feasibility"}  # of a converged design: round-off, different on every machine


def _close(a: float, b: float, rtol: float, atol: float) -> bool:
    return math.isclose(a, b, rel_tol=rtol, abs_tol=atol)


def _text(a: str, b: str, where: str, rtol: float, atol: float, out: list[str]) -> None:
    """Strings equal once their numbers are taken out, and their numbers close (a printed 6-digit number may
    differ in its last digit: compared with the printed precision as a floor)."""
    if NUMBER.sub("#", a) != NUMBER.sub("#", b):
        out.append(f"{where}: {a!r} != {b!r}")
        return
    for x, y in zip(NUMBER.findall(a), NUMBER.findall(b)):
        digits = len(re.sub(r"[^0-9]", "", y.split("e")[0].split("E")[0]).lstrip("0")) or 1
        if not _close(float(x), float(y), max(rtol, 10.0 ** (1 - digits)), atol):
            out.append(f"{where}: {x} != {y} in {b!r}")


def compare(new, ref, rtol: float, atol: float, where: str = "", out: list[str] | None = None) -> list[str]:
    """Every difference between ``new`` and ``ref`` (JSON values) beyond the tolerances, one line each."""
    out = [] if out is None else out
    if isinstance(ref, dict) and isinstance(new, dict):
        if set(new) != set(ref):
            out.append(f"{where}: keys {sorted(set(new) ^ set(ref))} in only one of the two")
        converged = ref.get("converged") is True and new.get("converged") is True
        for k in sorted(set(new) & set(ref)):
            if k in ROUND_OFF and converged:
                continue
            compare(new[k], ref[k], rtol, atol, f"{where}.{k}" if where else k, out)
    elif isinstance(ref, list) and isinstance(new, list):
        if len(new) != len(ref):
            out.append(f"{where}: {len(new)} entries != {len(ref)}")
        for i, (a, b) in enumerate(zip(new, ref)):
            compare(a, b, rtol, atol, f"{where}[{i}]", out)
    elif isinstance(ref, bool) or isinstance(new, bool) or ref is None or new is None:
        if new != ref:
            out.append(f"{where}: {new!r} != {ref!r}")
    elif isinstance(ref, (int, float)) and isinstance(new, (int, float)):
        if not _close(float(new), float(ref), rtol, atol):
            out.append(f"{where}: {new!r} != {ref!r}")
    elif isinstance(ref, str) and isinstance(new, str):
        _text(new, ref, where, rtol, atol, out)
    elif new != ref:
        out.append(f"{where}: {new!r} != {ref!r}")
    return out


def label(designs: list[dict], i: int) -> str:
    d = designs[i] if i < len(designs) else {}
    return f"{d.get('study', '?')}: {d.get('design', '?')}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("new", type=Path, help="designs.json of the run to check")
    ap.add_argument("ref", type=Path, help="designs.json to compare with (the committed one)")
    ap.add_argument("--rtol", type=float, default=5e-4, help="relative tolerance (default 5e-4: the printed digits)")
    ap.add_argument("--atol", type=float, default=1e-6, help="absolute tolerance near zero (default 1e-6)")
    args = ap.parse_args(argv)
    try:
        new, ref = (json.loads(p.read_text()) for p in (args.new, args.ref))
    except (OSError, ValueError) as exc:
        print(f"compare_designs: error: {exc}", file=sys.stderr)
        return 2
    diffs = compare(new, ref, args.rtol, args.atol)
    for d in diffs:
        m = re.match(r"\[(\d+)\]", d)
        print(f"{label(ref, int(m.group(1))) if m else ''}: {d}")
    print(f"{len(diffs)} difference(s) beyond rtol {args.rtol:g}, atol {args.atol:g}")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
