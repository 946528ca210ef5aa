"""What every command shares: messages on stderr, progress lines, number formatting, tables, loading a case with its
model, option checks, and the lines that say how an answer was verified."""

from __future__ import annotations

import math
import sys

from ..errors import CaseError

UNITS = {
    "SI": {"q": "Pa", "V": "m/s", "rho": "kg/m^3"},
    "in-lb-s": {"q": "psi", "V": "in/s", "rho": "lb-s^2/in^4"},
}

EXIT_NOT_CLEARED = 3


def eprint(msg: str) -> None:
    print(msg, file=sys.stderr)


class Progress:
    """Eigen-solution counter on stderr, only when stderr is a terminal."""

    def __init__(self, label: str):
        self.label = label
        self.on = sys.stderr.isatty()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        if self.on and done % 5 == 0:
            sys.stderr.write(f"\r{self.label}: {done} eigen-solutions ({total} sweep points)   ")
            sys.stderr.flush()
            self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\r" + " " * 70 + "\r")
            sys.stderr.flush()


def fmt(v, spec: str = ".6g") -> str:
    return "-" if v is None else format(v, spec)


def table(rows: list[tuple]) -> str:
    """Aligned columns; a row's last cell is not padded (so a long note does not widen the table)."""
    ncol = max(len(r) for r in rows)
    widths = [max([len(str(r[i])) for r in rows if len(r) > i + 1] or [0]) for i in range(ncol)]
    lines = []
    for r in rows:
        cells = [f"{str(c):<{widths[i]}}" if i < len(r) - 1 else str(c) for i, c in enumerate(r)]
        lines.append("  " + "  ".join(cells).rstrip())
    return "\n".join(lines)


def load(path: str):
    from ..case import load_case

    return load_case(path)


def float_option(value, option: str, positive: bool = True) -> float | None:
    """A numeric option: finite (and positive), else exit 2 naming the option."""
    if value is None:
        return None
    if not math.isfinite(value) or (positive and value <= 0):
        raise CaseError(option, "", f"must be {'positive and ' if positive else ''}finite, got {value}")
    if abs(value) > 1e30 or (positive and value < 1e-30):
        raise CaseError(option, "", f"{value:g} is outside the magnitudes omase works with (1e-30 .. 1e30)")
    return float(value)


def workers_option(value: int, option: str) -> int:
    """A number of worker processes: 1 to sweep.MAX_WORKERS (a larger one would fork until the process limit)."""
    from ..sweep import MAX_WORKERS

    if not 1 <= value <= MAX_WORKERS:
        raise CaseError(option, "", f"must be a number of worker processes, 1 to {MAX_WORKERS}; got {value}")
    return value


def density_option(value, case) -> float | None:
    """``--density``: a positive finite number no denser than any fluid (in the case's units)."""
    from ..case import density_value

    v = float_option(value, "--density")
    return None if v is None else density_value("--density", "", v, case.units)


def warn_verification(v, case, model=None, **question) -> None:
    """Each failed check on stderr, then what to do."""
    from ..analysis import advice

    if v.ok or not v.checked:
        if not v.checked and v.reason and "--no-verify" not in v.reason:
            eprint(f"omase: warning: not verified: {v.reason}")
        return
    for p in v.problems:
        eprint(f"omase: warning: {p}")
    if v.only_beyond_tables:  # no refit can help: the tables stop below those roots
        eprint("omase: warning: the answer above is not verified: the exact solution does not reach those roots")
        return
    eprint(f"omase: warning: the answer above disagrees with the exact solution; {advice(case, model, **question)}")


def verified_line(v, what: str) -> str:
    if not v.checked:
        return v.reason or "not verified"
    tol = v.tolerance
    if v.ok:
        return (
            f"ok: {what} within {100 * tol['q_f']:g} % (q_f) and {100 * tol['omega_f']:g} % (omega_f) of the exact "
            "solution, nothing missed"
            if what == "flutter"
            else f"ok: within {tol['gm_db']:g} dB and {tol['pm_deg']:g} deg of the exact broken-loop margins"
        )
    if v.only_beyond_tables:
        return "NOT verified: roots beyond the tabulated reduced frequencies (see the warnings)"
    return f"FAILED ({len(v.problems)} disagreement(s) with the exact solution, see the warnings)"


def diff(a, b, rel: bool = True) -> str:
    if a is None or b is None:
        return "" if a is None and b is None else "(one solution only)"
    d = 100 * (a / b - 1) if rel else a - b
    if rel and not b:
        return ""
    d = 0.0 if abs(d) < 5e-4 else d  # no "-0.000"
    return f"{d:+.3f} %" if rel else f"{d:+.3f}"
