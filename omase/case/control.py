"""The ``control`` section: surfaces, actuators (Eq. 6), sensors (Eq. 8), gains and the control law (filter
chains or matrices)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..control_law import BLOCKS, Block, ControlLaw, LawError, Loop, validate
from ..errors import CaseError, short
from .fields import check_keys, checked_array, real_list, real_number
from .files import load_npz
from .model import SENSOR_KINDS, Actuator, Sensor


def read_surfaces(file: str, top: dict) -> tuple[dict | None, list[str]]:
    """``control`` (None without one) and its surface names."""
    ctl = top.get("control")
    surfaces: list[str] = []
    if ctl is not None:
        ctl = check_keys(file, "control", ctl, "control")
        surfaces = ctl["surfaces"]
        if not isinstance(surfaces, list) or not surfaces or not all(isinstance(s, str) for s in surfaces):
            raise CaseError(file, "control.surfaces", "expected a non-empty list of names")
        if len(set(surfaces)) != len(surfaces):
            raise CaseError(file, "control.surfaces", "names must be unique")
    return ctl, surfaces


def read_control(file: str, ydir: Path, ctl: dict, surfaces: list[str], n: int):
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
            real_list(file, "control.gains", row)
        G = checked_array(file, "control.gains", gains, (len(actuators), len(sensors)))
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


def _entries(file: str, where: str, value: Any, empty: str = "expected a non-empty list"):
    """``(field, entry)`` of a non-empty list of mappings, each with its section's keys (``where[i]``)."""
    if not isinstance(value, list) or not value:
        raise CaseError(file, where, empty)
    for i, entry in enumerate(value):
        w = f"{where}[{i}]"
        check_keys(file, w, entry, f"{where}[]")
        yield w, entry


def _actuators(file: str, ctl: dict, surfaces: list[str]) -> list[Actuator]:
    """``control.actuators``: one per surface, a (rad/s), omega (rad/s), zeta (Eq. 6)."""
    actuators = []
    for w, a in _entries(file, "control.actuators", ctl["actuators"]):
        if a["surface"] not in surfaces:
            raise CaseError(
                file, f"{w}.surface", f"unknown surface {short(a['surface'])} (surfaces: {', '.join(surfaces)})"
            )
        actuators.append(
            Actuator(
                surface=a["surface"],
                a=real_number(file, f"{w}.a", a["a"], positive=True),
                omega=real_number(file, f"{w}.omega", a["omega"], positive=True),
                zeta=real_number(file, f"{w}.zeta", a["zeta"], positive=True),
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
    sensors = []
    for w, s in _entries(file, "control.sensors", ctl["sensors"]):
        if not isinstance(s["name"], str):
            raise CaseError(file, f"{w}.name", f"expected a string, got {short(s['name'])}")
        if s["kind"] not in SENSOR_KINDS:
            raise CaseError(file, f"{w}.kind", f"expected one of {', '.join(SENSOR_KINDS)}, got {short(s['kind'])}")
        real_list(file, f"{w}.modal", s["modal"])
        loc, dmod = s.get("location"), s.get("modal_d")
        if loc is not None:
            if not isinstance(loc, dict) or not loc:
                raise CaseError(file, f"{w}.location", "expected a mapping of coordinates, e.g. {y: 0.0}")
            loc = {str(k): real_number(file, f"{w}.location.{k}", v) for k, v in loc.items()}
        if dmod is not None:
            if loc is None or not isinstance(dmod, dict) or set(dmod) - set(loc):
                raise CaseError(file, f"{w}.modal_d", "needs location and one derivative row per coordinate in it")
            for key, row in dmod.items():
                real_list(file, f"{w}.modal_d.{key}", row)
            dmod = {str(k): checked_array(file, f"{w}.modal_d.{k}", v, (n,)) for k, v in dmod.items()}
        modal = checked_array(file, f"{w}.modal", s["modal"], (n,))
        sensors.append(Sensor(name=s["name"], kind=s["kind"], modal=modal, location=loc, modal_d=dmod))
    if len({s.name for s in sensors}) != len(sensors):
        raise CaseError(file, "control.sensors", "sensor names must be unique")
    return sensors


def _law(file: str, spec: Any, actuators: list[str], sensors: list[str]):
    """``control.law``: filter chains on loops of the gains, ``[{actuator, sensor, name?, blocks: [{kind:
    {param: value}}, ...]}, ...]`` (docs/conventions.md), validated like the rest of the case."""
    loops = []
    for w, lp in _entries(file, "control.law", spec, "expected a non-empty list of loops {actuator, sensor, blocks}"):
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
                    real_list(file, f"{wb}.tf.{k}", v)
                    p[k] = [real_number(file, f"{wb}.tf.{k}", x) for x in v]
                else:
                    p[k] = real_number(file, f"{wb}.{kind}.{k}", v)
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
    check_keys(file, "control.law", spec, "control.law")
    lfile, data = load_npz(file, ydir, spec["npz"], "control.law.npz")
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
        mats[key] = checked_array(lfile, key, data[key], shape) if key in data else np.zeros(shape)
    law = ControlLaw.from_matrices(mats["Ac"], mats["Bc"], mats["Cc"], mats["Dc"])
    try:
        validate(law, "control.law")
    except LawError as e:
        raise CaseError(lfile, e.field.removeprefix("control.law."), e.message) from None
    return law, spec["npz"]
