"""DiskMarginsComp: plant pencil, gains and q_d -> disk margins of every loop and of all loops at once."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..objective import smallest
from ..stability.damping import reference_frequency
from ..stability.disk import check_skew, disk_analysis, disk_margin_derivatives, loop_actuators
from ..statespace import ASEModel
from .at_design import AtDesignPressure
from .checks import declare_eig_checks


class DiskMarginsComp(AtDesignPressure, om.ExplicitComponent):
    """Disk sizes ``alpha`` at q_design (:mod:`omase.stability.disk`): ``disk_alpha`` per loop broken at an actuator
    command (the actuators with a nonzero gain in the model), ``disk_alpha_multi`` all loops at once (the D-scaled
    upper bound of mu, so a lower bound of the margin; with two loops or more) and ``disk_alpha_min``, a KS lower
    bound of the smallest of them: the smooth constraint ``disk_alpha_min >= alpha_req`` (alpha = 0.6646 is a
    disk of +-6 dB, +-36.8 deg at skew 0).

    A disk margin is a distance to instability: it falls to 0 as a root reaches the axis. At a design unstable at
    q_d, where no disk exists, every output is continued as ``-sigma`` of the most unstable root
    (:func:`omase.stability.disk.disk_continuation`, ``omega_ref`` as for FM): negative, continuous through 0 at
    the stability boundary, with a gradient that points back to stability (no floor).
    Partials analytic: one linear solve per peak (one eigen-solution when unstable), chained through the pencil
    arrays.
    """

    def initialize(self):
        self.options.declare("model", types=ASEModel, recordable=False)
        self.options.declare(
            "actuators",
            types=list,
            default=None,
            allow_none=True,
            desc="indices of the actuators whose loops are broken (default: those with a nonzero gain in the model)",
        )
        self.options.declare(
            "skew",
            types=float,
            default=0.0,
            check_valid=lambda name, value: check_skew(value, f"DiskMarginsComp option {name}"),
            desc="skew sigma, strictly between -1 and 1 (default 0: balanced)",
        )
        # rho = 200: the KS bound lies at most ln(n)/200 (0.008 for five margins) below the smallest disk size.
        self.options.declare("ks_rho", types=float, default=200.0, desc="KS parameter of disk_alpha_min (default 200)")
        self.options.declare(
            "omega_ref",
            default=None,
            allow_none=True,
            desc="rad/s, of the continuation -sigma at unstable designs (default: a tenth of the lowest elastic one)",
        )
        self.options.declare("q_units", default=None, allow_none=True, desc="units of q_design (default none)")
        self.options.declare("g_units", default=None, allow_none=True, desc="units of the gains (default none)")

    def setup(self):
        m = self.options["model"]
        acts = self.options["actuators"]
        self._acts = loop_actuators(m.G) if acts is None else [int(i) for i in acts]
        n = len(self._acts)
        self.add_pencil_inputs()
        self.add_output("disk_alpha", shape=n, desc="disk size of each loop (broken at its actuator command)")
        self._outs = ["disk_alpha", "disk_alpha_min"]
        if n > 1:
            self.add_output("disk_alpha_multi", val=0.0, desc="disk size of all loops at once (mu upper bound)")
            self._outs.insert(1, "disk_alpha_multi")
        self.add_output("disk_alpha_min", val=0.0, desc="KS lower bound of the smallest disk size")
        self.declare_partials(self._outs, self._wrt)
        declare_eig_checks(self, m)

    def _solve(self, inputs):
        """The core DiskResult (``result``)."""
        m = self.options["model"]
        w = self.options["omega_ref"]

        def solve(P, G, q_d):
            return disk_analysis(
                m,
                q_d,
                G=G,
                sigma=self.options["skew"],
                pencil=P,
                acts=self._acts,  # a loop whose gain is zero now keeps its place (its disk: 2/(1 + skew))
                omega_ref=reference_frequency(m.Ms, m.Ks) if w is None else w,
            )

        return self.solved(inputs, solve)

    def _values(self, res) -> list:
        """The margins in output order: each loop's, then the multiloop one (at an unstable design, the
        continuation ``(value, derivatives)`` for every one)."""
        if not res.stable:
            return [res.continuation] * (len(self._acts) + (len(self._acts) > 1))
        by = {d.loop: d for d in res.loops}
        vals = [by[i] for i in self._acts]
        return vals + ([res.multi] if res.multi is not None else [])

    def compute(self, inputs, outputs):
        res = self._solve(inputs)
        vals = self._values(res)
        a = np.array([v[0] if isinstance(v, tuple) else v.alpha for v in vals])
        n = len(self._acts)
        outputs["disk_alpha"] = a[:n]
        if n > 1:
            outputs["disk_alpha_multi"] = a[n]
        outputs["disk_alpha_min"] = smallest(a, self.options["ks_rho"])[0]

    def compute_partials(self, inputs, partials):
        res = self._solve(inputs)
        vals = self._values(res)
        n = len(self._acts)
        rows = []
        for v in vals:
            d = dict(v[1]) if isinstance(v, tuple) else disk_margin_derivatives(res.system, v)
            d["q_design"] = d.pop("q")
            rows.append(self._iface.restrict({k: d[k] for k in self._wrt}))
        a = np.array([v[0] if isinstance(v, tuple) else v.alpha for v in vals])
        _, w = smallest(a, self.options["ks_rho"])
        for k in self._wrt:
            J = np.array([r[k] for r in rows])
            partials["disk_alpha", k] = J[:n]
            if n > 1:
                partials["disk_alpha_multi", k] = J[n]
            partials["disk_alpha_min", k] = w @ J
