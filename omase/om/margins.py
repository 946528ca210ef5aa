"""MarginsComp: plant pencil, gains and q_d -> gain and phase margins of chosen loops (Eq. 11-12, 31-39)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..stability.margins import RANGE_END, margin_pencil_derivatives, margins
from ..statespace import ASEModel
from .at_design import AtDesignPressure
from .checks import declare_eig_checks

# OpenMDAO has no decibel unit: gain margins carry units=None and say "dB" in their description.
KEYS = (
    ("gm_pos", "gm_pos_db", None),
    ("gm_neg", "gm_neg_db", None),
    ("pm_pos", "pm_pos_deg", "deg"),
    ("pm_neg", "pm_neg_deg", "deg"),
)
# A margin with no crossing in the searched range is saturated at the range's end: at least 40 dB / 180 deg for a
# stable loop; for an unstable one with no restoring change in the range, the far end the other way (-40 dB, ...).
CAPS = RANGE_END


class MarginsComp(AtDesignPressure, om.ExplicitComponent):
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
        self.add_pencil_inputs()
        for _, out, unit in KEYS:
            self.add_output(out, shape=nl, units=unit, desc=f"{out.replace('_', ' ')} per loop [{unit or 'dB'}]")
            self.declare_partials(out, self._wrt)
        declare_eig_checks(self, m)

    def _solve(self, inputs):
        """The core MarginsResult (``result``) and its loops by (actuator, sensor)."""
        m = self.options["model"]
        loops = [tuple(ij) for ij in self.options["loops"]]
        res = self.solved(inputs, lambda P, G, q_d: margins(m, q_d, G=G, pencil=P, loops=loops, restoring=True))
        return res, {(lp.i, lp.j): lp for lp in res.loops}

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
