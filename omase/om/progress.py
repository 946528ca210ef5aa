"""One line per optimiser iteration: iteration, objective, the constraints at their bound, elapsed time.

A driver recorder (OpenMDAO calls it at every driver iteration), so it works with any driver and beside the
SqliteRecorder that keeps the history. ``omase.om.optimise_verified`` attaches one to every round when it is
given a ``progress`` callable, or when a process-wide sink is set (``omase design`` sets one per study, writing
to the terminal; ``--quiet`` leaves it unset).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from openmdao.recorders.case_recorder import CaseRecorder

from .optimality import scaled_bounds

_SINK: Callable[[str], None] | None = None
ACTIVE = 1e-4  # a constraint within this (in its scaled units) of a bound is reported as active


def set_sink(sink: Callable[[str], None] | None) -> None:
    """Where progress lines go when ``optimise_verified`` is given none (None: nowhere)."""
    global _SINK
    _SINK = sink


def sink() -> Callable[[str], None] | None:
    """The process-wide progress sink (None when unset)."""
    return _SINK


class ProgressRecorder(CaseRecorder):
    """Say each driver evaluation through ``say``: ``round r, evaluation i: J = ..., active: ..., t s``."""

    def __init__(self, say: Callable[[str], None], model, label: str = ""):
        super().__init__(record_viewer_data=False)
        self._say, self._model, self._label, self._t0, self._i = say, model, label, time.perf_counter(), 0
        self._cons = None

    def startup(self, recording_requester, comm=None):
        super().startup(recording_requester, comm)
        self._t0 = time.perf_counter()
        self._cons = None

    def record_iteration_driver(self, recording_requester, data, metadata):
        self._i += 1
        drv = recording_requester
        obj = {k: float(np.ravel(v)[0]) for k, v in drv.get_objective_values().items()}
        active = []
        if self._cons is None:
            self._cons = self._model.get_constraints(recurse=True)
        values = drv.get_constraint_values(driver_scaling=True)
        for name, meta in self._cons.items():
            v = np.ravel(values.get(name, []))
            if v.size == 0 or meta.get("equals") is not None:
                continue  # an equality holds at every feasible point: not news
            lo = scaled_bounds(meta, "lower", v.size, np.nan)
            hi = scaled_bounds(meta, "upper", v.size, np.nan)
            if np.any(np.abs(v - lo) < ACTIVE) or np.any(np.abs(v - hi) < ACTIVE):
                active.append(name.split(".")[-1])
        what = ", ".join(f"{k.split('.')[-1]} = {v:.6g}" for k, v in obj.items())
        self._say(
            f"{self._label}evaluation {self._i}: {what}; active: {', '.join(active) or 'none'}; "
            f"{time.perf_counter() - self._t0:.0f} s"
        )

    def record_iteration_system(self, recording_requester, data, metadata):
        pass

    def record_iteration_solver(self, recording_requester, data, metadata):
        pass

    def record_iteration_problem(self, recording_requester, data, metadata):
        pass

    def record_metadata_system(self, system, run_number=None):
        pass

    def record_metadata_solver(self, solver, run_number=None):
        pass

    def record_derivatives_driver(self, recording_requester, data, metadata):
        pass

    def record_viewer_data(self, model_viewer_data, key="Driver"):
        pass
