"""Control-law components: control effectiveness (Table 1), dependent gain (Eq. 40-41), roll moment (Eq. 40)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..static_aeroelastic import control_effectiveness, dependent_gain
from .checks import check_inputs, declare_cs_checks


class ControlEffectivenessComp(om.ExplicitComponent):
    """Elastic moment per unit deflection of each actuator's surface, ``L_delta`` (na,), at q_design.

    From the static aeroelastic solution of the current structure with the RFA's A0 (so it changes
    with Ks), or fixed values (option ``fixed``) like the paper's Table 1.
    """

    def initialize(self):
        self.options.declare("A0", types=np.ndarray, desc="steady aerodynamic matrix [As0 Ac0]")
        self.options.declare("r", types=np.ndarray, desc="coordinate combination whose force is the moment")
        self.options.declare("rigid", types=list, default=[], desc="held (rigid-body) coordinates")
        self.options.declare("surface_of", types=list, desc="surface column of each actuator")
        self.options.declare("fixed", default=None, allow_none=True, desc="fixed L_delta per actuator")
        self.options.declare("q_units", default=None, allow_none=True)

    def setup(self):
        n = self.options["A0"].shape[0]
        na = len(self.options["surface_of"])
        self.add_input("Ks", shape=(n, n), desc="generalized stiffness")
        self.add_input("q_design", val=np.nan, units=self.options["q_units"], desc="design dynamic pressure")
        self.add_output("L_delta", shape=na, desc="elastic moment per unit deflection, per actuator")
        if self.options["fixed"] is None:
            self.declare_partials("L_delta", ["Ks", "q_design"])
        declare_cs_checks(self)

    def compute(self, inputs, outputs):
        if self.options["fixed"] is not None:
            outputs["L_delta"] = self.options["fixed"]
            return
        check_inputs(self, inputs, ["Ks", "q_design"])
        e = self._eff(inputs)
        outputs["L_delta"] = e.elastic[self.options["surface_of"]]

    def _eff(self, inputs):
        o = self.options
        return control_effectiveness(inputs["Ks"], o["A0"], inputs["q_design"][0], o["r"], o["rigid"])

    def compute_partials(self, inputs, partials):
        if self.options["fixed"] is not None:
            return
        e = self._eff(inputs)
        s = self.options["surface_of"]
        partials["L_delta", "Ks"] = e.dKs[s].reshape(len(s), -1)
        partials["L_delta", "q_design"] = e.dq[s]


class DependentGainComp(om.ExplicitComponent):
    """``G`` with the dependent entry solved from the roll requirement ``sum_i G_i L_i = L_req``.

    Its partials make OpenMDAO's total derivatives the paper's constrained ones (Eq. 41). With
    ``dependent=None`` it passes ``G`` through unchanged.
    """

    def initialize(self):
        self.options.declare("shape", types=tuple)
        self.options.declare("dependent", default=None, allow_none=True, desc="actuator index of the dependent gain")
        self.options.declare("sensor", types=int, default=0, desc="sensor of the roll law")
        self.options.declare("L_req", types=float, default=0.0, desc="required moment per unit sensor reading")
        self.options.declare("g_units", default=None, allow_none=True)

    def setup(self):
        na, ns = self.options["shape"]
        u = self.options["g_units"]
        self.add_input("G", shape=(na, ns), units=u, desc="control gains (the dependent entry is ignored)")
        self.add_input("L_delta", val=np.ones(na), desc="elastic moment per unit deflection, per actuator")
        self.add_output("G_closed", shape=(na, ns), units=u, desc="gains meeting the roll requirement")
        dep, j = self.options["dependent"], self.options["sensor"]
        size = na * ns
        if dep is None:
            if size:  # an open-loop model has no gains: nothing to differentiate
                self.declare_partials("G_closed", "G", rows=np.arange(size), cols=np.arange(size), val=1.0)
            return
        keep = np.array([r for r in range(size) if r != dep * ns + j])
        rows = np.concatenate([keep, np.full(na, dep * ns + j)])
        cols = np.concatenate([keep, np.arange(na) * ns + j])
        self.declare_partials("G_closed", "G", rows=rows, cols=cols)
        self.declare_partials("G_closed", "L_delta", rows=np.full(na, dep * ns + j), cols=np.arange(na))
        declare_cs_checks(self)

    def compute(self, inputs, outputs):
        G = np.array(inputs["G"], copy=True)
        dep, j = self.options["dependent"], self.options["sensor"]
        if dep is not None:
            G[dep, j] = dependent_gain(G, inputs["L_delta"], self.options["L_req"], dep, j)[0]
        outputs["G_closed"] = G

    def compute_partials(self, inputs, partials):
        dep, j = self.options["dependent"], self.options["sensor"]
        if dep is None:
            return
        na, ns = self.options["shape"]
        _, dG, dL = dependent_gain(inputs["G"], inputs["L_delta"], self.options["L_req"], dep, j)
        partials["G_closed", "G"] = np.concatenate([np.ones(na * ns - 1), dG])
        partials["G_closed", "L_delta"] = dL


class RollMomentComp(om.ExplicitComponent):
    """Elastic moment per unit sensor reading, ``sum_i G_ij L_i`` (Eq. 40)."""

    def initialize(self):
        self.options.declare("shape", types=tuple)
        self.options.declare("sensor", types=int, default=0)
        self.options.declare("g_units", default=None, allow_none=True)

    def setup(self):
        na, ns = self.options["shape"]
        j = self.options["sensor"]
        self.add_input("G", shape=(na, ns), units=self.options["g_units"])
        self.add_input("L_delta", val=np.ones(na))
        self.add_output("roll_moment", val=0.0, desc="moment per unit sensor reading (Eq. 40)")
        self.declare_partials("roll_moment", "G", rows=np.zeros(na, int), cols=np.arange(na) * ns + j)
        self.declare_partials("roll_moment", "L_delta")
        declare_cs_checks(self)

    def compute(self, inputs, outputs):
        outputs["roll_moment"] = inputs["G"][:, self.options["sensor"]] @ inputs["L_delta"]

    def compute_partials(self, inputs, partials):
        partials["roll_moment", "G"] = inputs["L_delta"]
        partials["roll_moment", "L_delta"] = inputs["G"][:, self.options["sensor"]]
