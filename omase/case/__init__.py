"""Read, validate and write ``omase-case/1`` cases (YAML + NPZ), as specified in docs/conventions.md.

Every problem with the input raises :class:`omase.errors.CaseError` whose message names the file
and the field. A valid case round-trips exactly through :func:`save_case` / :func:`load_case`.

The package in the order a case is read: :mod:`.model` (the :class:`Case` and the format's constants), :mod:`.fields`
(the schema's keys per section, the checks of numbers, arrays and file names), :mod:`.files` (YAML and NPZ reading),
one module per section (:mod:`.structural`, :mod:`.aerodynamic`, :mod:`.control`), :mod:`.reader`
(:func:`load_case`) and :mod:`.writer` (:func:`save_case`).
"""

from ..errors import CaseError
from ..outputs import save_npz_atomic, write_atomic, write_atomic_text
from .fields import KEYS, REQUIRED, SCHEMA, SCHEMA_FILE, density_value, number, path_text
from .files import MAX_YAML_BYTES, read_yaml
from .model import (
    DENSITY_MAX,
    FORMAT,
    MAGNITUDE,
    MANUAL_RFA_KEYS,
    MAX_LAGS_LIMIT,
    RFA_METHODS,
    SENSOR_KINDS,
    UNITS,
    Actuator,
    Case,
    Sensor,
)
from .reader import load_case
from .writer import case_to_dict, save_case

__all__ = [
    "DENSITY_MAX",
    "FORMAT",
    "KEYS",
    "MAGNITUDE",
    "MANUAL_RFA_KEYS",
    "MAX_LAGS_LIMIT",
    "MAX_YAML_BYTES",
    "REQUIRED",
    "RFA_METHODS",
    "SCHEMA",
    "SCHEMA_FILE",
    "SENSOR_KINDS",
    "UNITS",
    "Actuator",
    "Case",
    "CaseError",
    "Sensor",
    "case_to_dict",
    "density_value",
    "load_case",
    "number",
    "path_text",
    "read_yaml",
    "save_case",
    "save_npz_atomic",
    "write_atomic",
    "write_atomic_text",
]
