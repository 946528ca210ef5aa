"""The checks every field of an input file passes: the schema's keys per section, numbers, arrays, file names.

Each refusal is a :class:`omase.errors.CaseError` naming the file and the field.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaseError, short
from ..outputs import NAME_MAX
from .model import DENSITY_MAX, MAGNITUDE

# The schema's shape - sections, their keys in order, required keys, types and defaults - is written once, as the JSON
# Schema shipped in the package (published as docs/omase-case-1.schema.json for editors); the reader takes each
# section's allowed and required keys from it, and checks the meaning (sizes, definiteness, names) in code below.
SCHEMA_FILE = Path(__file__).resolve().parents[1] / "schema" / "omase-case-1.schema.json"


SCHEMA: dict[str, Any] = json.loads(SCHEMA_FILE.read_text())


# Where each section the reader checks sits in the schema ("[]": the items of an array; an int: a oneOf branch).
_SECTIONS: dict[str, tuple] = {
    "": (),
    "reference": ("reference",),
    "structure": ("structure",),
    "aerodynamics": ("aerodynamics",),
    "aerodynamics.rfa": ("aerodynamics", "rfa"),
    "control": ("control",),
    "control.actuators[]": ("control", "actuators", "[]"),
    "control.sensors[]": ("control", "sensors", "[]"),
    "control.law[]": ("control", "law", 0, "[]"),
    "control.law": ("control", "law", 1),
    "analysis": ("analysis",),
    "analysis.tolerance": ("analysis", "tolerance"),
}


def _schema_node(where: tuple) -> dict[str, Any]:
    node = SCHEMA
    for step in where:
        if step == "[]":
            node = node["items"]
        else:
            node = node["oneOf"][step] if isinstance(step, int) else node["properties"][step]
    return node


# Allowed keys per section (a reader rejects any other key, naming it) and required ones, from the schema.
KEYS: dict[str, tuple[str, ...]] = {s: tuple(_schema_node(w)["properties"]) for s, w in _SECTIONS.items()}


REQUIRED: dict[str, tuple[str, ...]] = {s: tuple(_schema_node(w).get("required", ())) for s, w in _SECTIONS.items()}


def check_keys(file: str, where: str, section: Any, schema: str) -> dict:
    if not isinstance(section, dict):
        raise CaseError(file, where or "(top level)", f"expected a mapping, got {type(section).__name__}")
    allowed = KEYS[schema]
    unknown = [k for k in section if k not in allowed]
    if unknown:
        raise CaseError(
            file,
            where or "(top level)",
            f"unknown key {short(unknown[0])} (allowed: {', '.join(allowed)})",
        )
    for key in REQUIRED.get(schema, ()):
        if key not in section:
            raise CaseError(file, f"{where}.{key}" if where else key, "missing")
    return section


def real_number(file: str, where: str, value: Any, positive: bool = False, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        if isinstance(value, complex):
            raise CaseError(file, where, f"must be real, got complex {short(value)}")
        raise CaseError(file, where, f"expected a number, got {short(value)}")
    try:
        v = float(value)
    except OverflowError:  # an integer of hundreds of digits
        raise CaseError(
            file,
            where,
            f"an integer of {len(str(abs(value)))} digits is outside the magnitudes omase works with (1e-30 .. 1e30)",
        ) from None
    if not math.isfinite(v):
        raise CaseError(file, where, f"must be finite, got {short(value)}")
    if positive and (v < 0 or (v == 0 and not allow_zero)):
        raise CaseError(file, where, f"must be positive, got {short(value)}")
    if abs(v) > MAGNITUDE or (positive and 0 < v < 1 / MAGNITUDE):
        raise CaseError(file, where, f"{v:g} is outside the magnitudes omase works with (1e-30 .. 1e30)")
    return v


def number(file: str, where: str, value: Any, positive: bool = False) -> float:
    """A real number of an input file (any omase input): finite, within 1e-30 .. 1e30 in magnitude, positive when
    asked; else a CaseError naming the file and the field."""
    return real_number(file, where, value, positive=positive)


def real_list(file: str, where: str, values: Any) -> None:
    """Reject non-numbers (strings such as '1+2j', booleans, nested lists) in a YAML list."""
    if not isinstance(values, list):
        raise CaseError(file, where, f"expected a list of numbers, got {short(values)}")
    for v in values:
        real_number(file, where, v)


def density_value(file: str, where: str, value: float, units: str) -> float:
    """A fluid density (already a valid positive number), at most :data:`DENSITY_MAX` in the case's units."""
    top = DENSITY_MAX[units]
    if value > top:
        unit = "kg/m^3" if units == "SI" else "lb-s^2/in^4"
        raise CaseError(
            file, where, f"{value:g} {unit} is denser than any fluid (at most {top:g} {unit}); check the units"
        )
    return value


def checked_array(file: str, where: str, value: Any, shape: tuple, real: bool = True) -> np.ndarray:
    """Validate an array: numeric, finite, real where required, and of the given shape.

    ``shape`` holds ints or ``None`` (any length) per axis.
    """
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged YAML lists
        raise CaseError(file, where, f"not a numeric array ({exc})") from None
    if arr.dtype == bool:
        raise CaseError(file, where, "an array of booleans, not numbers")
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise CaseError(file, where, "not a numeric array")
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise CaseError(file, where, f"expected shape {want}, got {tuple(arr.shape)}")
    if np.iscomplexobj(arr):
        if real:
            raise CaseError(file, where, "must be real, got complex values")
    elif not real:
        arr = arr.astype(complex)
    if real:
        arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        raise CaseError(file, where, "contains NaN or inf")
    if arr.size and np.max(np.abs(arr)) > MAGNITUDE:
        raise CaseError(
            file, where, f"entries of magnitude {np.max(np.abs(arr)):.3g}, above 1e30 (the range omase works with)"
        )
    return arr


def path_text(file: str, where: str, value: Any) -> str:
    """A file name given in an input: a non-empty string without NUL or control characters whose every component
    fits the file system's limit (else a CaseError naming the field, exit 2, instead of an OS error later)."""
    if not isinstance(value, str) or not value:
        raise CaseError(file, where, f"expected a file name, got {short(value)}")
    if any(ord(ch) < 32 for ch in value):
        raise CaseError(file, where, f"a file name with a control character (NUL, newline): {value!r}")
    for part in Path(value).parts:
        if len(part.encode("utf-8", "surrogateescape")) > NAME_MAX:
            raise CaseError(file, where, f"a path component of {len(part)} characters (at most {NAME_MAX} bytes)")
    return value
