"""Reading an ``omase-case/1`` case: :func:`load_case`, section by section."""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaseError, short
from .aerodynamic import read_aerodynamics
from .control import read_control, read_surfaces
from .fields import check_keys, density_value, real_list, real_number
from .files import read_yaml
from .model import FORMAT, UNITS, Case
from .structural import read_structure, surface_arrays


def load_case(path: str | os.PathLike) -> Case:
    """Read and validate an ``omase-case/1`` YAML file and the NPZ files it names, section by section (each
    section's reader refuses what it cannot use with a CaseError naming the file and the field)."""
    path = Path(path)
    file = str(path)
    top, units, name = _top(file, read_yaml(path), path)
    b, V = _reference(file, top)
    ydir = path.parent
    s = read_structure(file, ydir, top)
    n = s["Ms"].shape[0]
    a = read_aerodynamics(file, ydir, top, path, s["st"], n)
    ctl, surfaces = read_surfaces(file, top)
    Mc, Qc, weights = surface_arrays(s, a, len(surfaces), ydir)
    no_loop = ([], [], np.zeros((0, 0)), None, None)  # actuators, sensors, G, law, law file without control
    actuators, sensors, G, law, law_file = read_control(file, ydir, ctl, surfaces, n) if ctl is not None else no_loop
    an = _analysis(file, top, units)
    st, ae, design_file = s["st"], a["ae"], s["design_file"]
    return Case(
        name=name,
        units=units,
        b=b,
        V=V,
        **{key: s[key] for key in ("Ms", "Ks", "Bs", "modes", "has_Bs", "design")},
        Mc=Mc,
        k=a["k"],
        Qs=a["Qs"],
        Qc=Qc,
        rfa=copy.deepcopy(a["rfa"]),
        weights=weights,
        surfaces=list(surfaces),
        actuators=actuators,
        sensors=sensors,
        G=G,
        **an,
        path=path,
        design_file=design_file,
        input_files=sorted(
            {st["npz"], ae["npz"]} | ({design_file} if design_file else set()) | ({law_file} if law_file else set())
        ),
        law=law,
    )


def _top(file: str, raw: Any, path: Path) -> tuple[dict, str, str]:
    """The top level: known keys, ``format``, ``units``, ``name``."""
    top = check_keys(file, "", raw if raw is not None else {}, "")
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
    ref = check_keys(file, "reference", top["reference"], "reference")
    b = real_number(file, "reference.semichord", ref["semichord"], positive=True)
    V = real_number(file, "reference.velocity", ref["velocity"], positive=True)
    return b, V


def _analysis(file: str, top: dict, units: str) -> dict[str, Any]:
    """``analysis``: q_design, q_max, density, densities, tolerance (the Case fields of those names)."""
    an = top.get("analysis") or {}
    an = check_keys(file, "analysis", an, "analysis")
    q_design = real_number(file, "analysis.q_design", an["q_design"], positive=True) if "q_design" in an else None
    q_max = real_number(file, "analysis.q_max", an["q_max"], positive=True) if "q_max" in an else None
    density = None
    if "density" in an:
        density = density_value(
            file, "analysis.density", real_number(file, "analysis.density", an["density"], True), units
        )
    densities = []
    if "densities" in an:
        real_list(file, "analysis.densities", an["densities"])
        densities = [
            density_value(file, "analysis.densities", real_number(file, "analysis.densities", d, positive=True), units)
            for d in an["densities"]
        ]
    tolerance = None
    if "tolerance" in an:
        tol = check_keys(file, "analysis.tolerance", an["tolerance"], "analysis.tolerance")
        tolerance = {k: real_number(file, f"analysis.tolerance.{k}", v, positive=True) for k, v in tol.items()}
    return {"q_design": q_design, "q_max": q_max, "density": density, "densities": densities, "tolerance": tolerance}
