"""DampingKSComp: plant pencil, gains and q_d -> KS of root damping up to q_d (1 + FM_req)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..stability.damping import N_Q, RHO, damping_ks
from ..statespace import PENCIL_ARRAYS, ASEModel
from .flutter import check_inputs, declare_eig_checks, nonempty_inputs, pencil_of
from .statespace import pencil_shapes


class DampingKSComp(om.ExplicitComponent):
    """``ks_damping`` = KS of ``Re(lambda)/|lambda|`` over all roots at ``n_q`` dynamic pressures up
    to ``q_d (1 + fm_req)`` (:func:`omase.stability.damping.damping_ks`): a smooth stand-in for the
    constraint ``FM >= fm_req``; constrain ``ks_damping <= -zeta_req``. Partials analytic (Eq. 15 per
    weighted root)."""

    def initialize(self):
        self.options.declare("model", types=ASEModel, recordable=False)
        self.options.declare("fm_req", types=float, default=0.44, desc="flutter margin the grid covers")
        self.options.declare("rho", types=float, default=RHO, desc="KS aggregation parameter")
        self.options.declare("n_q", types=int, default=N_Q, desc="dynamic pressures in the grid")
        self.options.declare("q_units", default=None, allow_none=True)
        self.options.declare("g_units", default=None, allow_none=True, desc="units of the gains")

    def setup(self):
        m = self.options["model"]
        for name, shape in pencil_shapes(m).items():
            self.add_input(name, shape=shape, desc=f"pencil array {name}")
        self.add_input("G", val=m.G, units=self.options["g_units"], desc="control gains (actuators x sensors)")
        self.add_input("q_design", val=1.0, units=self.options["q_units"], desc="design dynamic pressure")
        self.add_output("ks_damping", val=0.0, desc="KS of Re(lambda)/|lambda| up to q_d (1 + fm_req)")
        self._wrt = [*nonempty_inputs(m), "q_design"]
        self.declare_partials("ks_damping", self._wrt)
        declare_eig_checks(self, m, 1e5)
        # Ca's zero entries: a step of 1e-11 (the flutter default) is at KS's round-off level (the exp and
        # log of the aggregation amplify eigenvalue round-off), 1e-9 is well inside the linear range.
        self.set_check_partial_options(
            wrt="Ca", method="fd", form="central", step=1e-7, step_calc="rel_element", minimum_step=1e-9
        )
        self._cache = None

    def _solve(self, inputs):
        key = tuple(np.asarray(inputs[k]).tobytes() for k in [*PENCIL_ARRAYS, "G", "q_design"])
        if self._cache is None or self._cache[0] != key:
            check_inputs(self, inputs, [*PENCIL_ARRAYS, "G", "q_design"])
            o = self.options
            res = damping_ks(
                pencil_of(o["model"], inputs),
                float(inputs["q_design"][0].real),
                np.asarray(inputs["G"]).real,
                fm_req=o["fm_req"],
                rho=o["rho"],
                n_q=o["n_q"],
            )
            self._cache = (key, res)
        return self._cache[1]

    def compute(self, inputs, outputs):
        outputs["ks_damping"] = self._solve(inputs).value

    def compute_partials(self, inputs, partials):
        d = self._solve(inputs).derivatives
        for n in self._wrt:
            partials["ks_damping", n] = np.ravel(d[n])
