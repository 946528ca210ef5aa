"""Read, validate and write ``omase-case/1`` cases (YAML + NPZ), as specified in docs/conventions.md.

Every problem with the input raises :class:`omase.errors.CaseError` whose message names the file
and the field. A valid case round-trips exactly through :func:`save_case` / :func:`load_case`.
"""

from __future__ import annotations

import copy
import json
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .control_law import BLOCKS, Block, ControlLaw, LawError, Loop, to_spec, validate
from .errors import CaseError, short
from .outputs import NAME_MAX, save_npz_atomic, write_atomic, write_atomic_text  # noqa: F401 (re-exported)

FORMAT = "omase-case/1"
MAGNITUDE = 1e30  # every number of a case lies in [-1e30, 1e30]; positive quantities at least 1e-30 (README)
MAX_LAGS_LIMIT = 30
UNITS = ("SI", "in-lb-s")
# No fluid is denser than 1e5 kg/m^3 (water 1000, mercury 13 600): a larger density is a unit slip, and it puts
# V_max = sqrt(2 q_max / rho) so low that every root lies beyond the tabulated reduced frequencies.
DENSITY_MAX = {"SI": 1e5, "in-lb-s": 1e5 * 9.357e-8}  # kg/m^3; lb-s^2/in^4 (1 kg/m^3 = 9.357e-8 lb-s^2/in^4)
RFA_METHODS = ("minimum-state", "roger")
SENSOR_KINDS = ("rate", "acceleration")

# The schema's shape - sections, their keys in order, required keys, types and defaults - is written once, as the JSON
# Schema shipped in the package (published as docs/omase-case-1.schema.json for editors); the reader takes each
# section's allowed and required keys from it, and checks the meaning (sizes, definiteness, names) in code below.
SCHEMA_FILE = Path(__file__).resolve().parent / "schema" / "omase-case-1.schema.json"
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
_KEYS: dict[str, tuple[str, ...]] = {s: tuple(_schema_node(w)["properties"]) for s, w in _SECTIONS.items()}
_REQUIRED: dict[str, tuple[str, ...]] = {s: tuple(_schema_node(w).get("required", ())) for s, w in _SECTIONS.items()}
# Fit settings the automatic fit chooses itself; a case that gives one fixes its fit (auto: false).
MANUAL_RFA_KEYS = ("lags", "n_lags", "exact_k", "k_max")


@dataclass
class Actuator:
    """Third-order irreversible actuator ``a w^2 / ((s + a)(s^2 + 2 zeta w s + w^2))`` (Eq. 6)."""

    surface: str
    a: float
    omega: float
    zeta: float


@dataclass
class Sensor:
    """A rate (``y = c . xi_dot``) or acceleration (``y = c . xi_ddot``) sensor (Eq. 8)."""

    name: str
    kind: str
    modal: np.ndarray
    location: dict[str, float] | None = None  # e.g. {"y": 0.0, "x": 0.0}
    modal_d: dict[str, np.ndarray] | None = None  # d(modal)/d(coordinate), for Eq. 30


@dataclass
class Case:
    """An ``omase-case/1`` case in memory.

    Arrays: ``Ms, Ks, Bs`` (n, n); ``Mc`` (n, nc); ``k`` (nk,); ``Qs`` (nk, n, n) and ``Qc``
    (nk, n, nc) complex; ``G`` (n_actuators, n_sensors). ``rfa`` is the ``aerodynamics.rfa``
    mapping as written in the file; ``weights`` (nk, n, n + nc) are optional user RFA weights.
    """

    name: str
    units: str
    b: float
    V: float
    Ms: np.ndarray
    Ks: np.ndarray
    Bs: np.ndarray
    Mc: np.ndarray
    k: np.ndarray
    Qs: np.ndarray
    Qc: np.ndarray
    modes: list[str] | None = None
    rfa: dict[str, Any] = field(default_factory=dict)
    weights: np.ndarray | None = None
    surfaces: list[str] = field(default_factory=list)
    actuators: list[Actuator] = field(default_factory=list)
    sensors: list[Sensor] = field(default_factory=list)
    G: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    q_design: float | None = None
    q_max: float | None = None
    density: float | None = None
    densities: list[float] = field(default_factory=list)  # analysis.densities: further matched points the fit serves
    tolerance: dict[str, float] | None = None  # analysis.tolerance: verification tolerances (docs/conventions.md)
    path: Path | None = None
    has_Bs: bool = False
    design: dict[str, np.ndarray] | None = None  # structural design variables (Eq. 25-26), see load_case
    design_file: str | None = None
    input_files: list[str] = field(default_factory=list)  # the NPZ files the YAML names (relative to it)
    law: Any = None  # control.law: filter chains on loops of G (omase.control_law.ControlLaw), None: u = G y

    @property
    def n(self) -> int:
        """Number of structural modes."""
        return self.Ms.shape[0]

    @property
    def nc(self) -> int:
        """Number of control modes (surfaces)."""
        return self.Mc.shape[1]

    @property
    def directory(self) -> Path:
        """Folder that relative paths of this case refer to."""
        return self.path.parent if self.path is not None else Path.cwd()

    @property
    def file(self) -> str:
        """The case file's name for messages."""
        return str(self.path) if self.path is not None else "<case>"


def _check_keys(file: str, where: str, section: Any, schema: str) -> dict:
    if not isinstance(section, dict):
        raise CaseError(file, where or "(top level)", f"expected a mapping, got {type(section).__name__}")
    allowed = _KEYS[schema]
    unknown = [k for k in section if k not in allowed]
    if unknown:
        raise CaseError(
            file,
            where or "(top level)",
            f"unknown key {short(unknown[0])} (allowed: {', '.join(allowed)})",
        )
    for key in _REQUIRED.get(schema, ()):
        if key not in section:
            raise CaseError(file, f"{where}.{key}" if where else key, "missing")
    return section


def _real(file: str, where: str, value: Any, positive: bool = False, allow_zero: bool = False) -> float:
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
    return _real(file, where, value, positive=positive)


def density_value(file: str, where: str, value: float, units: str) -> float:
    """A fluid density (already a valid positive number), at most :data:`DENSITY_MAX` in the case's units."""
    top = DENSITY_MAX[units]
    if value > top:
        unit = "kg/m^3" if units == "SI" else "lb-s^2/in^4"
        raise CaseError(
            file, where, f"{value:g} {unit} is denser than any fluid (at most {top:g} {unit}); check the units"
        )
    return value


def _array(file: str, where: str, value: Any, shape: tuple, real: bool = True) -> np.ndarray:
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


def _structural(file: str, Ms: np.ndarray, Ks: np.ndarray) -> None:
    """Ms symmetric positive definite, Ks symmetric positive semidefinite (to a relative 1e-8)."""
    for name, A in (("Ms", Ms), ("Ks", Ks)):
        scale = max(float(np.max(np.abs(A))), 1e-300)
        asym = float(np.max(np.abs(A - A.T)))
        if asym > 1e-8 * scale:
            raise CaseError(
                file, name, f"not symmetric (largest |{name} - {name}^T| = {asym:.3g}, entries up to {scale:.3g})"
            )
    try:
        np.linalg.cholesky(0.5 * (Ms + Ms.T))
    except np.linalg.LinAlgError:
        raise CaseError(file, "Ms", "not positive definite: every generalized mass must be positive") from None
    w = np.linalg.eigvalsh(0.5 * (Ks + Ks.T))
    if w.size and w.min() < -1e-8 * max(abs(w).max(), 1e-300):
        raise CaseError(file, "Ks", f"not positive semidefinite (eigenvalue {w.min():.3g}): a stiffness is negative")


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


def _load_npz(file: str, yaml_dir: Path, rel: Any, where: str) -> tuple[str, dict[str, np.ndarray]]:
    path = yaml_dir / path_text(file, where, rel)
    if not path.is_file():
        raise CaseError(file, where, f"file not found: {path}")
    with open(path, "rb") as fh:
        if fh.read(4) != b"PK\x03\x04":
            raise CaseError(str(path), "", "not an NPZ archive (numpy.savez writes a zip file)")
    _npz_sizes(str(path))
    try:
        with np.load(path, allow_pickle=False) as data:
            return str(path), {k: data[k] for k in data.files}
    except Exception as exc:
        raise CaseError(str(path), "", f"not a readable NPZ file ({exc})") from None


MAX_NPZ_ELEMENTS = 20_000_000  # in all arrays of one NPZ file (160 MB of float64): far above any modal model


def _npz_sizes(file: str) -> None:
    """Read every member's header (shape and dtype) before anything is decompressed: a small archive that declares
    a huge array is refused in milliseconds, not after gigabytes of inflation."""
    total = 0
    try:
        with zipfile.ZipFile(file) as zf:
            for info in zf.infolist():
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    read = (
                        np.lib.format.read_array_header_1_0
                        if version == (1, 0)
                        else np.lib.format.read_array_header_2_0
                    )
                    shape, _, _ = read(fh)  # the header only
                total += math.prod(shape)
                if total > MAX_NPZ_ELEMENTS:
                    raise CaseError(
                        file,
                        info.filename.removesuffix(".npy"),
                        f"declares shape {shape}: more than {MAX_NPZ_ELEMENTS:,} numbers in the file, refused unread",
                    )
    except CaseError:
        raise
    except Exception as exc:
        raise CaseError(file, "", f"not a readable NPZ file ({exc})") from None


# A case or sweep spec is text of a few kB (matrices live in NPZ files); 256 kB parse in about 5 s.
MAX_YAML_BYTES = 256_000
MAX_ALIASES = 50  # YAML aliases a file may use (none is needed; a few nested ones can expand to gigabytes)


class _StrictLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses duplicate keys and more than MAX_ALIASES aliases."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases = getattr(self, "_aliases", 0) + 1
            if self._aliases > MAX_ALIASES:
                mark = self.peek_event().start_mark
                raise _YamlRefused(f"more than {MAX_ALIASES} YAML aliases (line {mark.line + 1}): refused")
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                dup = key in seen
            except TypeError:
                dup = False
            if dup:
                raise _YamlRefused(f"duplicate key {short(key)} at line {key_node.start_mark.line + 1}")
            if isinstance(key, (str, int, float, bool)):
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


class _YamlRefused(Exception):
    pass


def read_yaml(path: str | os.PathLike):
    """The YAML document of an input file; a missing, non-text or invalid file is a one-line CaseError (as are
    duplicate keys, YAML aliases beyond a small budget and files larger than a case can be)."""
    path = Path(path)
    file = str(path)
    if not path.is_file():
        raise CaseError(file, "", "file not found")
    if path.stat().st_size > MAX_YAML_BYTES:
        raise CaseError(
            file, "", f"larger than {MAX_YAML_BYTES // 1000} kB: not a case or spec file (matrices go in NPZ)"
        )
    try:
        return yaml.load(path.read_text(), Loader=_StrictLoader)  # noqa: S506 (a SafeLoader subclass)
    except _YamlRefused as exc:
        raise CaseError(file, "", str(exc)) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark is not None else ""
        raise CaseError(file, "", f"not valid YAML{line}") from None
    except UnicodeDecodeError:
        raise CaseError(file, "", "not a text file") from None
    except RecursionError:
        raise CaseError(file, "", "YAML nested too deep (a case is a few levels deep)") from None


def load_case(path: str | os.PathLike) -> Case:
    """Read and validate an ``omase-case/1`` YAML file and the NPZ files it names, section by section (each
    section's reader refuses what it cannot use with a CaseError naming the file and the field)."""
    path = Path(path)
    file = str(path)
    top, units, name = _top(file, read_yaml(path), path)
    b, V = _reference(file, top)
    ydir = path.parent
    s = _structure(file, ydir, top)
    n = s["Ms"].shape[0]
    a = _aerodynamics(file, ydir, top, path, s["st"], n)
    ctl, surfaces = _surfaces(file, top)
    Mc, Qc, weights = _surface_arrays(s, a, len(surfaces), ydir)
    no_loop = ([], [], np.zeros((0, 0)), None, None)  # actuators, sensors, G, law, law file without control
    actuators, sensors, G, law, law_file = _control(file, ydir, ctl, surfaces, n) if ctl is not None else no_loop
    an = _analysis(file, top, units)
    st, ae, design_file = s["st"], a["ae"], s["design_file"]
    return Case(
        name=name,
        units=units,
        b=b,
        V=V,
        Ms=s["Ms"],
        Ks=s["Ks"],
        Bs=s["Bs"],
        Mc=Mc,
        k=a["k"],
        Qs=a["Qs"],
        Qc=Qc,
        modes=s["modes"],
        rfa=copy.deepcopy(a["rfa"]),
        weights=weights,
        surfaces=list(surfaces),
        actuators=actuators,
        sensors=sensors,
        G=G,
        **an,
        path=path,
        has_Bs=s["has_Bs"],
        design=s["design"],
        design_file=design_file,
        input_files=sorted(
            {st["npz"], ae["npz"]} | ({design_file} if design_file else set()) | ({law_file} if law_file else set())
        ),
        law=law,
    )


def _top(file: str, raw: Any, path: Path) -> tuple[dict, str, str]:
    """The top level: known keys, ``format``, ``units``, ``name``."""
    top = _check_keys(file, "", raw if raw is not None else {}, "")
    if top["format"] != FORMAT:
        raise CaseError(file, "format", f"expected {short(FORMAT)}, got {short(top['format'])}")
    units = top.get("units", "SI")
    if units not in UNITS:
        raise CaseError(file, "units", f"expected one of {', '.join(UNITS)}, got {short(units)}")
    name = top.get("name", path.stem)
    if not isinstance(name, str):
        raise CaseError(file, "name", f"expected a string, got {short(name)}")
    return top, units, name


def _reference(file: str, top: dict) -> tuple[float, float]:
    """``reference``: semichord b and airspeed V."""
    ref = _check_keys(file, "reference", top["reference"], "reference")
    b = _real(file, "reference.semichord", ref["semichord"], positive=True)
    V = _real(file, "reference.velocity", ref["velocity"], positive=True)
    return b, V


def _structure(file: str, ydir: Path, top: dict) -> dict[str, Any]:
    """``structure``: Ms, Ks (checked as a structure), Bs, the design arrays and the mode names."""
    st = _check_keys(file, "structure", top["structure"], "structure")
    sfile, sdata = _load_npz(file, ydir, st["npz"], "structure.npz")
    for key in ("Ms", "Ks"):
        if key not in sdata:
            raise CaseError(sfile, key, "missing")
    unknown = [k for k in sdata if k not in ("Ms", "Ks", "Bs", "Mc")]
    # A shared structure/aerodynamics NPZ may hold the aerodynamic arrays too.
    unknown = [k for k in unknown if k not in ("k", "Qs", "Qc", "W")]
    if unknown:
        raise CaseError(sfile, unknown[0], "unknown array (allowed: Ms, Ks, Bs, Mc)")
    Ms = _array(sfile, "Ms", sdata["Ms"], (None, None))
    n = Ms.shape[0]
    if Ms.shape != (n, n) or n == 0:
        raise CaseError(sfile, "Ms", f"expected a square (n, n) matrix, got {Ms.shape}")
    Ks = _array(sfile, "Ks", sdata["Ks"], (n, n))
    _structural(sfile, Ms, Ks)
    has_Bs = "Bs" in sdata
    Bs = _array(sfile, "Bs", sdata["Bs"], (n, n)) if has_Bs else np.zeros((n, n))
    design, design_file = None, None
    if "design" in st:
        design_file = st["design"]
        dfile, ddata = _load_npz(file, ydir, design_file, "structure.design")
        design = _design_arrays(dfile, ddata, n, None)
    modes = st.get("modes")
    if modes is not None:
        if not isinstance(modes, list) or not all(isinstance(m, str) for m in modes):
            raise CaseError(file, "structure.modes", "expected a list of names")
        if len(modes) != n:
            raise CaseError(file, "structure.modes", f"expected {n} names (one per mode), got {len(modes)}")
    return {
        "st": st,
        "sfile": sfile,
        "sdata": sdata,
        "Ms": Ms,
        "Ks": Ks,
        "Bs": Bs,
        "has_Bs": has_Bs,
        "design": design,
        "design_file": design_file,
        "modes": modes,
    }


def _aerodynamics(file: str, ydir: Path, top: dict, path: Path, st: dict, n: int) -> dict[str, Any]:
    """``aerodynamics``: the reduced frequencies k, Qs, and the fit settings ``rfa``."""
    ae = _check_keys(file, "aerodynamics", top["aerodynamics"], "aerodynamics")
    afile, adata = _load_npz(file, ydir, ae["npz"], "aerodynamics.npz")
    for key in ("k", "Qs"):
        if key not in adata:
            raise CaseError(afile, key, "missing")
    k = _array(afile, "k", adata["k"], (None,))
    nk = k.size
    if nk < 2:
        raise CaseError(afile, "k", f"need at least 2 reduced frequencies, got {nk}")
    if np.any(k < 0):
        raise CaseError(afile, "k", "reduced frequencies must be non-negative")
    if np.any(np.diff(k) <= 0):
        raise CaseError(afile, "k", "reduced frequencies must be strictly increasing")
    Qs = _array(afile, "Qs", adata["Qs"], (nk, n, n), real=False)

    rfa = ae.get("rfa", {}) or {}
    rfa = _check_keys(file, "aerodynamics.rfa", rfa, "aerodynamics.rfa")
    _validate_rfa(file, rfa)
    if "fit" in rfa:
        path_text(file, "aerodynamics.rfa.fit", rfa["fit"])
        reads = {path.name, Path(st["npz"]).name, Path(ae["npz"]).name} | (
            {Path(st["design"]).name} if "design" in st else set()
        )
        if rfa["fit"] in reads:
            raise CaseError(file, "aerodynamics.rfa.fit", f"{short(rfa['fit'])} is a file the case reads; name another")
    if k[0] != 0.0:
        raise CaseError(afile, "k", "the rational function fit needs k = 0 (steady) as the first reduced frequency")
    return {"ae": ae, "afile": afile, "adata": adata, "k": k, "Qs": Qs, "rfa": rfa}


def _surfaces(file: str, top: dict) -> tuple[dict | None, list[str]]:
    """``control`` (None without one) and its surface names."""
    ctl = top.get("control")
    surfaces: list[str] = []
    if ctl is not None:
        ctl = _check_keys(file, "control", ctl, "control")
        surfaces = ctl["surfaces"]
        if not isinstance(surfaces, list) or not surfaces or not all(isinstance(s, str) for s in surfaces):
            raise CaseError(file, "control.surfaces", "expected a non-empty list of names")
        if len(set(surfaces)) != len(surfaces):
            raise CaseError(file, "control.surfaces", "names must be unique")
    return ctl, surfaces


def _surface_arrays(s: dict, a: dict, nc: int, ydir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Mc, Qc (one column per surface) and the fit weights W; the design arrays at p = 1 against Ms, Ks, Mc."""
    sfile, sdata, afile, adata = s["sfile"], s["sdata"], a["afile"], a["adata"]
    n, nk = s["Ms"].shape[0], a["k"].size
    if "Mc" in sdata:
        Mc = _array(sfile, "Mc", sdata["Mc"], (n, nc))
    elif nc:
        raise CaseError(sfile, "Mc", f"missing (the case has {nc} control surfaces)")
    else:
        Mc = np.zeros((n, 0))
    if "Qc" in adata:
        Qc = _array(afile, "Qc", adata["Qc"], (nk, n, nc), real=False)
    elif nc:
        raise CaseError(afile, "Qc", f"missing (the case has {nc} control surfaces)")
    else:
        Qc = np.zeros((nk, n, 0), dtype=complex)
    weights = None
    if "W" in adata:
        weights = _array(afile, "W", adata["W"], (nk, n, n + nc))
        if np.any(weights < 0):
            raise CaseError(afile, "W", "RFA weights must be non-negative")
    design, design_file = s["design"], s["design_file"]
    if design is not None:
        for key, mat in (("Ms", s["Ms"]), ("Ks", s["Ks"]), ("Mc", Mc)):
            at_one = design[f"{key}0"] + design[f"d{key}"].sum(axis=0)
            scale = max(float(np.abs(mat).max()), 1.0) if mat.size else 1.0
            if at_one.shape != mat.shape or not np.allclose(at_one, mat, rtol=1e-9, atol=1e-12 * scale):
                raise CaseError(
                    str(ydir / design_file),
                    f"{key}0, d{key}",
                    f"at p = 1 the design matrices must give the case's {key}",
                )
    if a["rfa"].get("weights") == "user" and weights is None:
        raise CaseError(afile, "W", "missing (aerodynamics.rfa.weights is 'user')")
    return Mc, Qc, weights


def _control(file: str, ydir: Path, ctl: dict, surfaces: list[str], n: int):
    """``control``: actuators, sensors, gains and the law (``(actuators, sensors, G, law, law file)``)."""
    actuators = _actuators(file, ctl, surfaces)
    sensors = _sensors(file, ctl, n)
    law, law_file = None, None
    matrix_law = isinstance(ctl.get("law"), dict)
    if "gains" in ctl:
        gains = ctl["gains"]
        if not isinstance(gains, list) or not all(isinstance(r, list) for r in gains):
            raise CaseError(file, "control.gains", "expected a list of rows (one per actuator)")
        for row in gains:
            _real_list(file, "control.gains", row)
        G = _array(file, "control.gains", gains, (len(actuators), len(sensors)))
    elif matrix_law:
        G = np.ones((len(actuators), len(sensors)))  # each loop's scale factor: the matrices as they are
    else:
        raise CaseError(file, "control.gains", "missing")
    if "law" in ctl:
        if matrix_law:
            law, law_file = _matrix_law(file, ydir, ctl["law"], len(actuators), len(sensors))
        else:
            law = _law(file, ctl["law"], [a.surface for a in actuators], [x.name for x in sensors])
    return actuators, sensors, G, law, law_file


def _actuators(file: str, ctl: dict, surfaces: list[str]) -> list[Actuator]:
    """``control.actuators``: one per surface, a (rad/s), omega (rad/s), zeta (Eq. 6)."""
    acts = ctl["actuators"]
    if not isinstance(acts, list) or not acts:
        raise CaseError(file, "control.actuators", "expected a non-empty list")
    actuators = []
    for i, a in enumerate(acts):
        w = f"control.actuators[{i}]"
        _check_keys(file, w, a, "control.actuators[]")
        if a["surface"] not in surfaces:
            raise CaseError(
                file, f"{w}.surface", f"unknown surface {short(a['surface'])} (surfaces: {', '.join(surfaces)})"
            )
        actuators.append(
            Actuator(
                surface=a["surface"],
                a=_real(file, f"{w}.a", a["a"], positive=True),
                omega=_real(file, f"{w}.omega", a["omega"], positive=True),
                zeta=_real(file, f"{w}.zeta", a["zeta"], positive=True),
            )
        )
    driven = [a.surface for a in actuators]
    for s in surfaces:
        if driven.count(s) != 1:
            raise CaseError(
                file, "control.actuators", f"surface {short(s)} needs exactly one actuator, has {driven.count(s)}"
            )
    return actuators


def _sensors(file: str, ctl: dict, n: int) -> list[Sensor]:
    """``control.sensors``: name, kind (rate or acceleration), modal row, and an optional location with the
    modal row's derivatives (Eq. 30)."""
    sens = ctl["sensors"]
    if not isinstance(sens, list) or not sens:
        raise CaseError(file, "control.sensors", "expected a non-empty list")
    sensors = []
    for j, s in enumerate(sens):
        w = f"control.sensors[{j}]"
        _check_keys(file, w, s, "control.sensors[]")
        if not isinstance(s["name"], str):
            raise CaseError(file, f"{w}.name", f"expected a string, got {short(s['name'])}")
        if s["kind"] not in SENSOR_KINDS:
            raise CaseError(file, f"{w}.kind", f"expected one of {', '.join(SENSOR_KINDS)}, got {short(s['kind'])}")
        _real_list(file, f"{w}.modal", s["modal"])
        loc, dmod = s.get("location"), s.get("modal_d")
        if loc is not None:
            if not isinstance(loc, dict) or not loc:
                raise CaseError(file, f"{w}.location", "expected a mapping of coordinates, e.g. {y: 0.0}")
            loc = {str(k): _real(file, f"{w}.location.{k}", v) for k, v in loc.items()}
        if dmod is not None:
            if loc is None or not isinstance(dmod, dict) or set(dmod) - set(loc):
                raise CaseError(file, f"{w}.modal_d", "needs location and one derivative row per coordinate in it")
            for key, row in dmod.items():
                _real_list(file, f"{w}.modal_d.{key}", row)
            dmod = {str(k): _array(file, f"{w}.modal_d.{k}", v, (n,)) for k, v in dmod.items()}
        modal = _array(file, f"{w}.modal", s["modal"], (n,))
        sensors.append(Sensor(name=s["name"], kind=s["kind"], modal=modal, location=loc, modal_d=dmod))
    if len({s.name for s in sensors}) != len(sensors):
        raise CaseError(file, "control.sensors", "sensor names must be unique")
    return sensors


def _analysis(file: str, top: dict, units: str) -> dict[str, Any]:
    """``analysis``: q_design, q_max, density, densities, tolerance (the Case fields of those names)."""
    an = top.get("analysis") or {}
    an = _check_keys(file, "analysis", an, "analysis")
    q_design = _real(file, "analysis.q_design", an["q_design"], positive=True) if "q_design" in an else None
    q_max = _real(file, "analysis.q_max", an["q_max"], positive=True) if "q_max" in an else None
    density = None
    if "density" in an:
        density = density_value(file, "analysis.density", _real(file, "analysis.density", an["density"], True), units)
    densities = []
    if "densities" in an:
        _real_list(file, "analysis.densities", an["densities"])
        densities = [
            density_value(file, "analysis.densities", _real(file, "analysis.densities", d, positive=True), units)
            for d in an["densities"]
        ]
    tolerance = None
    if "tolerance" in an:
        tol = _check_keys(file, "analysis.tolerance", an["tolerance"], "analysis.tolerance")
        tolerance = {k: _real(file, f"analysis.tolerance.{k}", v, positive=True) for k, v in tol.items()}
    return {"q_design": q_design, "q_max": q_max, "density": density, "densities": densities, "tolerance": tolerance}


def _law(file: str, spec: Any, actuators: list[str], sensors: list[str]):
    """``control.law``: filter chains on loops of the gains, ``[{actuator, sensor, name?, blocks: [{kind:
    {param: value}}, ...]}, ...]`` (docs/conventions.md), validated like the rest of the case."""
    if not isinstance(spec, list) or not spec:
        raise CaseError(file, "control.law", "expected a non-empty list of loops {actuator, sensor, blocks}")
    loops = []
    for li, lp in enumerate(spec):
        w = f"control.law[{li}]"
        _check_keys(file, w, lp, "control.law[]")
        for key, names in (("actuator", actuators), ("sensor", sensors)):
            if lp[key] not in names:
                raise CaseError(file, f"{w}.{key}", f"unknown {key} {short(lp[key])} (known: {', '.join(names)})")
        name = lp.get("name", "")
        if not isinstance(name, str):
            raise CaseError(file, f"{w}.name", f"expected a string, got {short(name)}")
        blocks = lp["blocks"]
        if not isinstance(blocks, list) or not blocks:
            raise CaseError(file, f"{w}.blocks", "expected a non-empty list of blocks, e.g. [{notch: {omega: ...}}]")
        out = []
        for bi, b in enumerate(blocks):
            wb = f"{w}.blocks[{bi}]"
            if not isinstance(b, dict) or len(b) != 1:
                raise CaseError(file, wb, f"expected one block {{kind: {{parameters}}}}, kinds: {', '.join(BLOCKS)}")
            kind, params = next(iter(b.items()))
            if kind not in BLOCKS:
                raise CaseError(file, wb, f"unknown block {short(kind)} (known: {', '.join(BLOCKS)})")
            if not isinstance(params, dict):
                raise CaseError(file, f"{wb}.{kind}", f"expected a mapping of {', '.join(BLOCKS[kind])}")
            p = {}
            for k, v in params.items():
                if kind == "tf" and k in ("num", "den"):
                    _real_list(file, f"{wb}.tf.{k}", v)
                    p[k] = [_real(file, f"{wb}.tf.{k}", x) for x in v]
                else:
                    p[k] = _real(file, f"{wb}.{kind}.{k}", v)
            out.append(Block(kind, p))
        loops.append(Loop(actuators.index(lp["actuator"]), sensors.index(lp["sensor"]), out, name))
    law = ControlLaw(loops)
    try:
        validate(law, "control.law")
    except LawError as e:
        raise CaseError(file, e.field, e.message) from None
    return law


MAX_LAW_STATES = 2000  # states of a law in matrix form once realised loop by loop


def _matrix_law(file: str, ydir: Path, spec: Any, na: int, ns: int):
    """``control.law: {npz: law.npz}`` with ``Ac (nc, nc)``, ``Bc (nc, ns)``, ``Cc (na, nc)`` (all three, or none
    for a static law) and ``Dc (na, ns)`` (default 0): ``x_c' = Ac x_c + Bc y``, ``u = Cc x_c + Dc y``."""
    _check_keys(file, "control.law", spec, "control.law")
    lfile, data = _load_npz(file, ydir, spec["npz"], "control.law.npz")
    unknown = sorted(set(data) - {"Ac", "Bc", "Cc", "Dc"})
    if unknown:
        raise CaseError(lfile, unknown[0], "unknown array (a law holds Ac, Bc, Cc, Dc)")
    have = [k for k in ("Ac", "Bc", "Cc") if k in data]
    if have and len(have) != 3:
        missing = next(k for k in ("Ac", "Bc", "Cc") if k not in data)
        raise CaseError(lfile, missing, "missing (a dynamic law needs Ac, Bc and Cc together)")
    if not have and "Dc" not in data:
        raise CaseError(lfile, "Dc", "missing (a law needs Dc, or Ac, Bc and Cc)")
    nc = data["Ac"].shape[0] if have and data["Ac"].ndim == 2 else 0
    if na * ns * nc > MAX_LAW_STATES:  # realised loop by loop: every loop holds the law's nc states
        raise CaseError(
            lfile,
            "Ac",
            f"{nc} states on {na} x {ns} loops would give {na * ns * nc} states (at most {MAX_LAW_STATES}); "
            "give the law as filter chains or with fewer states",
        )
    mats = {}
    for key, shape in (("Ac", (nc, nc)), ("Bc", (nc, ns)), ("Cc", (na, nc)), ("Dc", (na, ns))):
        mats[key] = _array(lfile, key, data[key], shape) if key in data else np.zeros(shape)
    law = ControlLaw.from_matrices(mats["Ac"], mats["Bc"], mats["Cc"], mats["Dc"])
    try:
        validate(law, "control.law")
    except LawError as e:
        raise CaseError(lfile, e.field.removeprefix("control.law."), e.message) from None
    return law, spec["npz"]


DESIGN_ARRAYS = ("names", "Ms0", "Ks0", "Mc0", "dMs", "dKs", "dMc")


def _design_arrays(file: str, data: dict, n: int, nc: int | None) -> dict[str, np.ndarray]:
    """Structural design variables in a fixed modal basis: ``Ks = Ks0 + sum_i p_i dKs[i]`` etc.
    (Eq. 25-26); ``names`` (nv,), ``Ms0, Ks0`` (n, n), ``Mc0`` (n, nc), ``dMs, dKs`` (nv, n, n),
    ``dMc`` (nv, n, nc); at ``p = 1`` the matrices are the case's own."""
    for key in DESIGN_ARRAYS:
        if key not in data:
            raise CaseError(file, key, "missing")
    unknown = [k for k in data if k not in DESIGN_ARRAYS]
    if unknown:
        raise CaseError(file, unknown[0], f"unknown array (allowed: {', '.join(DESIGN_ARRAYS)})")
    names = [str(x) for x in np.atleast_1d(data["names"])]
    nv = len(names)
    out: dict[str, Any] = {"names": np.array(names)}
    ncol = data["Mc0"].shape[1] if np.ndim(data["Mc0"]) == 2 else None
    for key, shape in (
        ("Ms0", (n, n)),
        ("Ks0", (n, n)),
        ("Mc0", (n, ncol)),
        ("dMs", (nv, n, n)),
        ("dKs", (nv, n, n)),
        ("dMc", (nv, n, ncol)),
    ):
        out[key] = _array(file, key, data[key], shape)
    return out


def _real_list(file: str, where: str, values: Any) -> None:
    """Reject non-numbers (strings such as '1+2j', booleans, nested lists) in a YAML list."""
    if not isinstance(values, list):
        raise CaseError(file, where, f"expected a list of numbers, got {short(values)}")
    for v in values:
        _real(file, where, v)


def _validate_rfa(file: str, rfa: dict) -> None:
    method = rfa.get("method", "minimum-state")
    if method not in RFA_METHODS:
        raise CaseError(
            file, "aerodynamics.rfa.method", f"expected one of {', '.join(RFA_METHODS)}, got {short(method)}"
        )
    if "lags" in rfa:
        lags = rfa["lags"]
        _real_list(file, "aerodynamics.rfa.lags", lags)
        if not lags:
            raise CaseError(file, "aerodynamics.rfa.lags", "expected at least one lag root")
        if any(float(g) <= 0 for g in lags):
            raise CaseError(file, "aerodynamics.rfa.lags", "lag roots are given as -R and must be positive")
        if len(set(float(g) for g in lags)) != len(lags):
            raise CaseError(file, "aerodynamics.rfa.lags", "lag roots must be distinct")
    for key in ("n_lags", "max_iter"):
        v = rfa.get(key, 1)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise CaseError(file, f"aerodynamics.rfa.{key}", f"expected a positive integer, got {short(v)}")
    if rfa.get("n_lags", 1) > MAX_LAGS_LIMIT or len(rfa.get("lags", [])) > MAX_LAGS_LIMIT:
        raise CaseError(file, "aerodynamics.rfa.n_lags", f"at most {MAX_LAGS_LIMIT} lag roots")
    if rfa.get("max_iter", 1) > 10000:
        raise CaseError(file, "aerodynamics.rfa.max_iter", f"at most 10000 iterations, got {rfa['max_iter']}")
    if "auto" in rfa and not isinstance(rfa["auto"], bool):
        raise CaseError(file, "aerodynamics.rfa.auto", f"expected true or false, got {short(rfa['auto'])}")
    if rfa.get("auto") is True:
        fixed = [k for k in MANUAL_RFA_KEYS if k in rfa]
        if fixed:
            raise CaseError(
                file,
                f"aerodynamics.rfa.{fixed[0]}",
                "fixes the fit, but auto: true lets omase choose it (set auto: false)",
            )
    if "max_lags" in rfa:
        v = rfa["max_lags"]
        if isinstance(v, bool) or not isinstance(v, int) or not 2 <= v <= MAX_LAGS_LIMIT:
            raise CaseError(
                file, "aerodynamics.rfa.max_lags", f"expected an integer in 2..{MAX_LAGS_LIMIT}, got {short(v)}"
            )
    if "weights" in rfa and rfa["weights"] not in ("normalised", "uniform", "user"):
        raise CaseError(
            file, "aerodynamics.rfa.weights", f"expected normalised, uniform or user, got {short(rfa['weights'])}"
        )
    if "exact_k" in rfa:
        _real_list(file, "aerodynamics.rfa.exact_k", rfa["exact_k"])
        if any(float(x) <= 0 for x in rfa["exact_k"]):
            raise CaseError(file, "aerodynamics.rfa.exact_k", "must be positive (k = 0 is always fitted exactly)")
    if "tol" in rfa:
        _real(file, "aerodynamics.rfa.tol", rfa["tol"], positive=True)
    if "k_max" in rfa:
        _real(file, "aerodynamics.rfa.k_max", rfa["k_max"], positive=True)
    if "fit" in rfa:
        name = rfa["fit"]
        # The stored fit is an output: a plain file name beside the case, never a path elsewhere.
        if not isinstance(name, str) or not name or Path(name).name != name or not name.endswith(".npz"):
            raise CaseError(
                file, "aerodynamics.rfa.fit", f"expected a file name ending in .npz beside the case, got {short(name)}"
            )


def case_to_dict(case: Case, npz_name: str, law_name: str | None = None) -> dict[str, Any]:
    """The YAML mapping of a case whose arrays are stored in ``npz_name`` (a law in matrix form in ``law_name``)."""
    out: dict[str, Any] = {
        "format": FORMAT,
        "name": case.name,
        "units": case.units,
        "reference": {"semichord": case.b, "velocity": case.V},
        "structure": {"npz": npz_name},
        "aerodynamics": {"npz": npz_name},
    }
    if case.modes is not None:
        out["structure"]["modes"] = list(case.modes)
    if case.rfa:
        out["aerodynamics"]["rfa"] = copy.deepcopy(case.rfa)
    if case.actuators:
        out["control"] = {
            "surfaces": list(case.surfaces),
            "actuators": [
                {"surface": a.surface, "a": float(a.a), "omega": float(a.omega), "zeta": float(a.zeta)}
                for a in case.actuators
            ],
            "sensors": [_sensor_dict(s) for s in case.sensors],
            "gains": [[float(v) for v in row] for row in case.G],
        }
        if case.law is not None and case.law.matrices is not None:
            out["control"]["law"] = {"npz": law_name}
        elif case.law is not None:
            out["control"]["law"] = to_spec(
                case.law, [a.surface for a in case.actuators], [s.name for s in case.sensors]
            )
    an = {}
    for key in ("q_design", "q_max", "density"):
        val = getattr(case, key)
        if val is not None:
            an[key] = float(val)
    if case.densities:
        an["densities"] = [float(d) for d in case.densities]
    if case.tolerance:
        an["tolerance"] = {k: float(v) for k, v in case.tolerance.items()}
    if an:
        out["analysis"] = an
    return out


def _sensor_dict(s: Sensor) -> dict[str, Any]:
    out: dict[str, Any] = {"name": s.name, "kind": s.kind, "modal": [float(v) for v in s.modal]}
    if s.location is not None:
        out["location"] = {k: float(v) for k, v in s.location.items()}
    if s.modal_d is not None:
        out["modal_d"] = {k: [float(x) for x in v] for k, v in s.modal_d.items()}
    return out


def save_case(case: Case, path: str | os.PathLike) -> Path:
    """Write ``case`` as ``path`` (YAML) plus ``<stem>.npz`` beside it, both atomically.

    Returns the YAML path. Reading it back with :func:`load_case` gives the same case exactly.
    """
    path = Path(path)
    npz_name = f"{path.stem}.npz"
    arrays = {"Ms": case.Ms, "Ks": case.Ks, "k": case.k, "Qs": case.Qs}
    if case.has_Bs or np.any(case.Bs):  # never drop a damping matrix the caller set
        arrays["Bs"] = case.Bs
        case.has_Bs = True
    if case.nc:
        arrays["Mc"] = case.Mc
        arrays["Qc"] = case.Qc
    if case.weights is not None:
        arrays["W"] = case.weights
    save_npz_atomic(path.parent / npz_name, **arrays)
    law_name = f"{path.stem}.law.npz"
    if case.law is not None and case.law.matrices is not None:
        save_npz_atomic(path.parent / law_name, **dict(zip(("Ac", "Bc", "Cc", "Dc"), case.law.matrices)))
    data = case_to_dict(case, npz_name, law_name)
    if case.design is not None:
        design_name = f"{path.stem}.design.npz"
        save_npz_atomic(path.parent / design_name, **case.design)
        data["structure"]["design"] = design_name
        case.design_file = design_name
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    write_atomic_text(path, text)
    case.path = path
    return path
