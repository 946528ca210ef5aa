"""StateSpaceComp: structure, actuators and sensors -> the open-loop plant pencil (Eq. 4-8)."""

from __future__ import annotations

import openmdao.api as om

from ..statespace import PENCIL_ARRAYS, ASEModel, model_inputs, model_with_inputs, pencil_partials
from .checks import check_inputs, declare_cs_checks


def pencil_shapes(model: ASEModel) -> dict[str, tuple[int, int]]:
    """Shapes of the pencil arrays that components pass to each other."""
    P = model.pencil()
    return {k: getattr(P, k).shape for k in PENCIL_ARRAYS}


class StateSpaceComp(om.ExplicitComponent):
    """``Ms, Ks, Bs, Mc``, actuator ``a, omega, zeta`` and sensor rows -> ``E0, F0, B, Cv, Ca``.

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
        for name, shape in pencil_shapes(m).items():
            self.add_output(name, shape=shape, desc=f"pencil array {name}")
        for (arr, inp), (rows, cols, _) in pencil_partials(m).items():
            if rows.size:
                self.declare_partials(arr, inp, rows=rows, cols=cols)
        declare_cs_checks(self)

    def _model(self, inputs):
        return model_with_inputs(self.options["model"], {k: inputs[k] for k in model_inputs(self.options["model"])})

    def compute(self, inputs, outputs):
        # The inputs a user sets are checked here, by their own names (downstream they would surface as 'F0').
        check_inputs(self, inputs, list(model_inputs(self.options["model"])))
        P = self._model(inputs).pencil()
        for name in PENCIL_ARRAYS:
            outputs[name] = getattr(P, name)

    def compute_partials(self, inputs, partials):
        for (arr, inp), (rows, _, vals) in pencil_partials(self._model(inputs)).items():
            if rows.size:
                partials[arr, inp] = vals
