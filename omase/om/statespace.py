"""StateSpaceComp: structure, actuators and sensors -> the open-loop plant pencil (Eq. 4-8), passed on through the
pencil interface (:mod:`omase.om.pencil`)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..statespace import ASEModel, model_inputs, model_with_inputs, pencil_partials
from .checks import check_inputs, declare_cs_checks
from .pencil import PencilInterface, pencil_names, pencil_shapes, pencil_values

__all__ = ["PencilInterface", "StateSpaceComp", "pencil_names", "pencil_shapes", "pencil_values"]


class StateSpaceComp(om.ExplicitComponent):
    """``Ms, Ks, Bs, Mc``, actuator ``a, omega, zeta`` and sensor rows -> ``E0, F0, B, Cv, Ca`` at their pattern
    (:class:`PencilInterface`).

    The q-dependent parts ``E1, F1`` hold only the RFA and ``b/V`` and stay in the model option.
    Partials are sparse: each input enters one block of one array (Eq. 24, 29, 30).
    """

    def initialize(self):
        self.options.declare("model", types=ASEModel, recordable=False, desc="layout, RFA, b, V, sensor kinds")

    def setup(self):
        m = self.options["model"]
        vals = model_inputs(m)
        units = {"actuator_a": "rad/s", "actuator_omega": "rad/s"}
        for name, v in vals.items():
            self.add_input(name, val=v, units=units.get(name), desc=name.replace("_", " "))
        self._iface = PencilInterface(m)
        for name, shape in self._iface.shapes.items():
            self.add_output(name, shape=shape, desc=f"pencil array {name} at its pattern (PencilInterface)")
        for (arr, inp), (rows, cols, _) in pencil_partials(m).items():
            if rows.size:
                self.declare_partials(arr, inp, rows=np.searchsorted(self._iface.pattern[arr], rows), cols=cols)
        declare_cs_checks(self)

    def _model(self, inputs):
        return model_with_inputs(self.options["model"], {k: inputs[k] for k in model_inputs(self.options["model"])})

    def compute(self, inputs, outputs):
        # The inputs a user sets are checked here, by their own names (downstream they would surface as 'F0').
        check_inputs(self, inputs, list(model_inputs(self.options["model"])))
        P = self._model(inputs).pencil()
        for name, v in self._iface.values(P).items():
            outputs[name] = v

    def compute_partials(self, inputs, partials):
        for (arr, inp), (rows, _, vals) in pencil_partials(self._model(inputs)).items():
            if rows.size:
                partials[arr, inp] = vals
