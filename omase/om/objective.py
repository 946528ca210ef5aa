"""ObjectiveComp: J = 0.1/FM + 1/GM_m (Eq. 42-43); FMBoundComp: the margin of J bounded by each mechanism's."""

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


class FMBoundComp(om.ExplicitComponent):
    """``FM_gap = [FM_f - FM_b, FM_div - FM_b]``: with ``FM_gap >= 0`` a design variable ``FM_b`` in J is the
    smaller of the flutter and the zero-frequency margins at an optimum (J decreases in FM), without the kink of
    ``FM = min(FM_f, FM_div)`` where the two meet (``DesignSpec.fm_bound``). Linear: constant partials."""

    def setup(self):
        self.add_input("FM_f", val=1.0, desc="flutter margin of the flutter crossing (q_f - q_d)/q_d")
        self.add_input("FM_div", val=1.0, desc="margin of the zero-frequency crossing (q_div - q_d)/q_d")
        self.add_input("FM_b", val=0.0, desc="the flutter margin J is made of, bounded by both")
        self.add_output("FM_gap", shape=2, desc="FM_f - FM_b, FM_div - FM_b (>= 0 at a feasible design)")
        self.declare_partials("FM_gap", "FM_f", rows=[0], cols=[0], val=1.0)
        self.declare_partials("FM_gap", "FM_div", rows=[1], cols=[0], val=1.0)
        self.declare_partials("FM_gap", "FM_b", rows=[0, 1], cols=[0, 0], val=-1.0)
        declare_cs_checks(self)

    def compute(self, inputs, outputs):
        outputs["FM_gap"] = [inputs["FM_f"][0] - inputs["FM_b"][0], inputs["FM_div"][0] - inputs["FM_b"][0]]
