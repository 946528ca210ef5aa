"""Structural design in design modes that follow the structure: design cycles of optimise - verify - refit.

A case whose structural variables act in a large fixed basis (Eq. 25-26, :mod:`omase.structure.basis`) is
designed in cycles, as NASTRAN SOL 200 updates its modes every design cycle: cycle c takes the lowest ``n``
modes of the basis problem at its start design ``p_c`` (:func:`omase.structure.design_modes.design_mode_case`:
Eq. 25-26 projected on them, their GAFs from the basis's tables, their own automatic fit) and runs
:func:`omase.om.verified.optimise_verified` on that case from ``p_c`` (analytic partials of the projected model,
every final design checked against the exact solution of its tables). The design it ends at starts the next
cycle with that design's modes. The run has converged when a cycle ends verified and first-order optimal
within ``move_tol`` of where it started (so the final design's model is its own design modes); it says which
cycle ended it and why otherwise. The numerics are the core's; this module only sequences them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..fits import fit_case
from ..optimality import Optimality
from ..structure.design_modes import design_mode_case
from .progress import sink
from .verified import VerifiedOptimisation, design_values, optimise_verified


@dataclass
class Cycle:
    """One design cycle: its start design ``p`` and the natural frequencies of its design modes [rad/s], the
    verified optimisation on them, the design it ended at and the largest move of a variable relative to its
    range (upper - lower)."""

    index: int
    p: np.ndarray
    omega: np.ndarray
    result: VerifiedOptimisation
    end: np.ndarray
    move: float

    def line(self) -> str:
        """The cycle for reports and logs."""
        r = self.result
        state = "verified" if r.verified else "NOT verified"
        conv = r.optimality.message if r.optimality is not None else "not checked"
        return (
            f"cycle {self.index}: {self.omega.size} design modes at p = [{', '.join(f'{x:.4g}' for x in self.p)}] "
            f"({', '.join(f'{w:.4g}' for w in self.omega)} rad/s); {len(r.rounds)} round(s), final design {state}, "
            f"{conv}; largest move {self.move:.2g} of a variable's range"
        )


@dataclass
class DesignModeOptimisation:
    """The outcome: every cycle, the last cycle's case (its design modes) and result, and whether the run
    converged (the last cycle verified, first-order optimal and within ``move_tol`` of its start)."""

    cycles: list[Cycle]
    case: object
    converged: bool
    message: str
    optimality: Optimality | None = None
    lines: list[str] = field(default_factory=list)

    @property
    def result(self) -> VerifiedOptimisation:
        return self.cycles[-1].result

    @property
    def problem(self):
        return self.result.problem


def optimise_design_modes(
    case,
    n_modes: int,
    make_driver: Callable[[], object],
    start: dict | None = None,
    max_cycles: int = 8,
    move_tol: float = 1e-3,
    log: Callable[[str], None] | None = None,
    progress: Callable[[str], None] | None = None,
    **kwargs,
) -> DesignModeOptimisation:
    """Design ``case`` (structural design arrays in a fixed basis, ``structure.design`` with ``p0``, ``lower``,
    ``upper``) in cycles of its lowest ``n_modes`` design modes (see the module).

    ``start`` sets design inputs of the first cycle (``{"p_struct": ..., "G": ...}``; default: the case's
    ``p0``); ``kwargs`` go to :func:`optimise_verified` (``constraints``, ``objective``, ``struct="case"``,
    ``recorder``: cycle c > 0 records to ``<stem>.cycle<c><suffix>`` and its rounds beside it, ...). At most
    ``max_cycles`` cycles; ``move_tol``: the largest move of a variable, relative to its range, of a converged
    cycle.
    """
    tell = progress or sink()

    def say(msg: str) -> None:
        for f in (log, tell):
            if f is not None:
                f(msg)

    d = case.design
    if d is None or "lower" not in d or "upper" not in d:
        raise ValueError(
            f"{case.file}: design cycles need structural design arrays with bounds (structure.design: lower, upper)"
        )
    span = np.asarray(d["upper"], float) - np.asarray(d["lower"], float)
    span = np.where(span > 0, span, 1.0)  # a variable fixed by its bounds does not move: any scale
    values = dict(start or {})
    p = np.asarray(values.get("p_struct", d.get("p0", np.ones(len(d["names"])))), float).ravel()
    recorder = kwargs.pop("recorder", None)
    cycles: list[Cycle] = []
    lines: list[str] = []
    for c in range(max_cycles):
        dm = design_mode_case(case, p, n_modes)
        omega = np.sqrt(np.maximum(np.diag(dm.Ks), 0.0))
        say(f"design cycle {c}: the lowest {n_modes} modes at p = [{', '.join(f'{x:.4g}' for x in p)}]")
        rec = None
        if recorder is not None:
            rp = Path(recorder)
            rec = rp if c == 0 else rp.with_name(f"{rp.stem}.cycle{c}{rp.suffix}")
        values["p_struct"] = p
        res = optimise_verified(
            dm, make_driver, start=values, recorder=rec, log=log, progress=progress, rfa=fit_case(dm), **kwargs
        )
        end = np.asarray(res.problem.get_val("p_struct"), float).ravel().copy()
        move = float(np.max(np.abs(end - p) / span))
        cy = Cycle(c, p.copy(), omega, res, end, move)
        cycles.append(cy)
        lines.append(cy.line())
        say(cy.line())
        opt = res.optimality
        done = res.verified and opt is not None and opt.converged
        if done and move <= move_tol:
            msg = f"converged in cycle {c}: verified, first-order optimal, within {move_tol:g} of its design modes"
            return DesignModeOptimisation(cycles, dm, True, msg, opt, lines)
        if not res.verified:
            msg = f"stopped in cycle {c}: {res.message}"
            return DesignModeOptimisation(cycles, dm, False, msg, opt, lines)
        values = design_values(res.problem)
        p = end
        if c < max_cycles - 1:
            res.problem.cleanup()
    msg = (
        f"NOT converged: after {max_cycles} design cycles the last moved {cycles[-1].move:.2g} of a variable's "
        f"range from its design modes (tolerance {move_tol:g})"
    )
    return DesignModeOptimisation(cycles, dm, False, msg, cycles[-1].result.optimality, lines)
