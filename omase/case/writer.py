"""Writing a case: YAML and its NPZ files, atomically, so that :func:`omase.case.load_case` reads it back exactly."""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..control_law import to_spec
from ..outputs import save_npz_atomic, write_atomic_text
from .model import FORMAT, Case, Sensor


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
