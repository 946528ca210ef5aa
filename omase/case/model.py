"""The ``omase-case/1`` case in memory (:class:`Case`, its actuators and sensors) and the format's constants."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "omase-case/1"


MAGNITUDE = 1e30  # every number of a case lies in [-1e30, 1e30]; positive quantities at least 1e-30 (README)


MAX_LAGS_LIMIT = 30


UNITS = ("SI", "in-lb-s")


# No fluid is denser than 1e5 kg/m^3 (water 1000, mercury 13 600): a larger density is a unit slip, and it puts
# V_max = sqrt(2 q_max / rho) so low that every root lies beyond the tabulated reduced frequencies.
DENSITY_MAX = {"SI": 1e5, "in-lb-s": 1e5 * 9.357e-8}  # kg/m^3; lb-s^2/in^4 (1 kg/m^3 = 9.357e-8 lb-s^2/in^4)


RFA_METHODS = ("minimum-state", "roger")


SENSOR_KINDS = ("rate", "acceleration")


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
