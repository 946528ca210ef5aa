"""MarginsComp: plant pencil, gains and q_d -> gain and phase margins of chosen loops (Eq. 11-12, 31-39)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..stability.margins import DB, GAIN_RANGE, margin_pencil_derivatives, margins
from ..statespace import ASEModel
from .checks import check_inputs, declare_eig_checks
from .flutter import nonempty_inputs
from .pencil import PencilInterface

# OpenMDAO has no decibel unit: gain margins carry units=None and say "dB" in their description.
KEYS = (
    ("gm_pos", "gm_pos_db", None),
    ("gm_neg", "gm_neg_db", None),
    ("pm_pos", "pm_pos_deg", "deg"),
    ("pm_neg", "pm_neg_deg", "deg"),
)
# A margin with no crossing in the searched range is saturated at the range's end: at least 40 dB / 180 deg for a
# stable loop; for an unstable one with no restoring change in the range, the far end the other way (-40 dB, ...).
CAPS = {"gm_pos": DB * np.log(GAIN_RANGE), "gm_neg": -DB * np.log(GAIN_RANGE), "pm_pos": 180.0, "pm_neg": -180.0}


class MarginsComp(om.ExplicitComponent):
    """Positive and negative gain and phase margins of each loop ``(i, j)`` in ``loops`` at q_design.

    The loop is broken at ``G_ij`` only. When the nominal loop is unstable at q_design each margin is the signed
    change that restores stability (a negative GM+ or PM+, a positive GM- or PM-), with its Eq. 31-39 partials,
    so an optimiser gets a way back. A margin without a crossing in the searched range (gain 0.01x..100x, phase
    +-180 deg) is saturated at that bound with zero partials (for an unstable loop, at the opposite bound).
    For a constraint that stays smooth where margins appear and vanish, use ``MarginDampingKSComp``.
    """

    def initialize(self):
        self.options.declare("model", types=ASEModel, recordable=False)
        self.options.declare("loops", types=list, desc="(actuator, sensor) index pairs of the gains examined")
        self.options.declare("q_units", default=None, allow_none=True)
        self.options.declare("g_units", default=None, allow_none=True, desc="units of the gains")

    def setup(self):
        m = self.options["model"]
        nl = len(self.options["loops"])
        self._iface = PencilInterface(m)
        for name, shape in self._iface.shapes.items():
            self.add_input(name, shape=shape, desc=f"pencil array {name} at its pattern (PencilInterface)")
        self.add_input("G", val=m.G, units=self.options["g_units"], desc="control gains (actuators x sensors)")
        self.add_input("q_design", val=np.nan, units=self.options["q_units"], desc="design dynamic pressure")
        self._wrt = [*nonempty_inputs(m), "q_design"]
        for _, out, unit in KEYS:
            self.add_output(out, shape=nl, units=unit, desc=f"{out.replace('_', ' ')} per loop [{unit or 'dB'}]")
            self.declare_partials(out, self._wrt)
        declare_eig_checks(self, m)
        self._cache = None

    @property
    def result(self):
        """The core result (MarginsResult) of the last evaluation, for reports and the exact check (None before)."""
        return None if self._cache is None else self._cache[1]

    def _solve(self, inputs):
        key = tuple(np.asarray(inputs[k]).tobytes() for k in [*self._iface.names, "G", "q_design"])
        if self._cache is None or self._cache[0] != key:
            check_inputs(self, inputs, [*self._iface.names, "G", "q_design"])
            m = self.options["model"]
            G = np.asarray(inputs["G"]).real.copy()
            loops = [tuple(ij) for ij in self.options["loops"]]
            q_d = float(inputs["q_design"][0])
            res = margins(m, q_d, G=G, pencil=self._iface.pencil(inputs), loops=loops, restoring=True)
            by_loop = {(lp.i, lp.j): lp for lp in res.loops}
            self._cache = (key, res, by_loop)
        return self._cache[1], self._cache[2]

    def compute(self, inputs, outputs):
        res, by_loop = self._solve(inputs)
        for key, out, _ in KEYS:
            vals = []
            for ij in self.options["loops"]:
                lp = by_loop.get(tuple(ij))
                if lp is None or getattr(lp, key).value is None:
                    vals.append(CAPS[key] if res.stable else -CAPS[key])
                else:
                    vals.append(getattr(lp, key).value)
            outputs[out] = vals

    def compute_partials(self, inputs, partials):
        res, by_loop = self._solve(inputs)
        m = self.options["model"]
        sizes = {**{k: s[0] for k, s in self._iface.shapes.items()}, "G": m.G.size, "q_design": 1}
        for key, out, _ in KEYS:
            jac = {n: np.zeros((len(self.options["loops"]), sizes[n])) for n in self._wrt}
            for r, ij in enumerate(self.options["loops"]):
                lp = by_loop.get(tuple(ij))
                if lp is None:
                    continue
                d = margin_pencil_derivatives(res, lp, key)
                if d is None:
                    continue
                d = self._iface.restrict({n: d[n] for n in self._wrt})
                for n in self._wrt:
                    jac[n][r] = d[n]
            for n, v in jac.items():
                partials[out, n] = v
