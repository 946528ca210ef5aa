"""ObjectiveComp: J = 0.1/FM + 1/GM_m (Eq. 42-43)."""

from __future__ import annotations

import openmdao.api as om

from ..objective import objective
from .checks import declare_cs_checks


class ObjectiveComp(om.ExplicitComponent):
    """The paper's objective; GM_m is the smallest positive gain margin (active-branch derivative),
    or its KS lower bound with option ``ks_rho``."""

    def initialize(self):
        self.options.declare("n_loops", types=int)
        self.options.declare("ks_rho", default=None, allow_none=True, desc="KS aggregation parameter (1/dB)")
        self.options.declare("fm_weight", types=float, default=0.1, desc="weight of 1/FM (the paper: 0.1)")

    def setup(self):
        self.add_input("FM", val=1.0, desc="flutter margin")
        self.add_input("gm_pos_db", shape=self.options["n_loops"], desc="positive gain margins [dB]")
        self.add_output("J", val=0.0, desc="fm_weight/FM + 1/GM_m (the paper: 0.1/FM + 1/GM_m)")
        self.declare_partials("J", ["FM", "gm_pos_db"])
        declare_cs_checks(self)

    def compute(self, inputs, outputs):
        o = self.options
        outputs["J"] = objective(inputs["FM"][0], inputs["gm_pos_db"], o["ks_rho"], o["fm_weight"])[0]

    def compute_partials(self, inputs, partials):
        o = self.options
        _, dfm, dgm = objective(inputs["FM"][0], inputs["gm_pos_db"], o["ks_rho"], o["fm_weight"])
        partials["J", "FM"] = dfm
        partials["J", "gm_pos_db"] = dgm
