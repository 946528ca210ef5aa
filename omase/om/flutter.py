"""FlutterComp: plant pencil and gains -> q_f, omega_f and the flutter margin FM (Eq. 10, 18-19)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..stability.damping import reference_frequency
from ..stability.flutter import flutter, start_instability
from ..statespace import ASEModel, pencil_eigen_derivatives
from .checks import check_inputs, declare_eig_checks
from .pencil import PencilInterface


class FlutterComp(om.ExplicitComponent):
    """Lowest instability of the closed loop in (0, q_max]: flutter, divergence, and the flutter margin.

    Outputs: ``q_f``, ``omega_f`` (the lowest crossing with omega > 0), ``q_div`` (the lowest zero-frequency
    crossing: static divergence, a rigid-body or roll-subsidence root destabilised by feedback, a control
    reversal), ``q_inst = min(q_f, q_div)`` and ``FM = q_inst/q_d - 1``: Eq. 10 counts every root, so the
    margin an optimiser constrains is the one ``omase analyse`` clears on. Partials by Eq. 18-19 from one
    eigen-triplet of the crossing: ``dq/dA = -Re(dlambda/dA)/Re(dlambda/dq)`` for every entry A of the pencil
    arrays and gains (at a real root dlambda is real: the same formula). A quantity with no crossing below
    ``q_max`` is reported as ``q_max`` (a lower bound, documented saturation) with zero partials. When an
    elastic root is unstable already at the smallest q (a loop unstable without airflow), ``q_f``, ``q_div`` and
    ``q_inst`` are 0 and ``FM = -1 - sigma`` with ``sigma = Re(lambda)/sqrt(|lambda|^2 + omega_ref^2)`` of the
    most unstable root (:func:`omase.stability.flutter.start_instability`): FM is continuous where the
    instability reaches q -> 0 and its gradient points back to stability.

    ``result`` is the core :class:`~omase.stability.flutter.FlutterResult` of the last evaluation (crossings,
    kinds, the critical eigen-triplets), for reports and the exact check.
    """

    def initialize(self):
        self.options.declare("model", types=ASEModel, recordable=False)
        self.options.declare("q_max", types=float, desc="top of the q range searched (units of q_units)")
        self.options.declare("n_q", types=int, default=61, desc="initial sweep points (default 61)")
        self.options.declare("q_units", default=None, allow_none=True, desc="units of q (default none)")
        self.options.declare("g_units", default=None, allow_none=True, desc="units of the gains (default none)")
        self.options.declare("with_fm", types=bool, default=True, desc="also FM = (q_inst - q_d)/q_d (Eq. 10)")
        self.options.declare(
            "omega_ref",
            types=float,
            default=None,
            allow_none=True,
            desc="rad/s: the damping indicator of a design unstable from the start is Re/sqrt(|lambda|^2 + "
            "omega_ref^2) (default: a tenth of the lowest elastic frequency)",
        )

    def setup(self):
        m = self.options["model"]
        qu = self.options["q_units"]
        self._iface = PencilInterface(m)
        for name, shape in self._iface.shapes.items():
            self.add_input(name, shape=shape, desc=f"pencil array {name} at its pattern (PencilInterface)")
        self.add_input("G", val=m.G, units=self.options["g_units"], desc="control gains (actuators x sensors)")
        self.add_output("q_f", val=1.0, units=qu, desc="flutter dynamic pressure (omega > 0)")
        self.add_output("omega_f", val=1.0, units="rad/s", desc="flutter frequency")
        self.add_output("q_div", val=1.0, units=qu, desc="lowest zero-frequency instability (divergence)")
        self.add_output("q_inst", val=1.0, units=qu, desc="lowest instability of any kind, min(q_f, q_div)")
        self._wrt = self._iface.wrt
        self._outs = ["q_f", "omega_f", "q_div", "q_inst"]
        self.declare_partials(self._outs, self._wrt)
        if self.options["with_fm"]:
            # No default that could pass for a design dynamic pressure: NaN until it is set (refused by name).
            self.add_input("q_design", val=np.nan, units=qu, desc="design dynamic pressure")
            self.add_output("FM", val=0.0, desc="flutter margin (q_inst - q_d)/q_d")
            self.declare_partials("FM", [*self._wrt, "q_design"])
        declare_eig_checks(self, m)
        self._key = None
        self.result = None
        self._start = None

    def _solve(self, inputs):
        names = [*self._iface.names, "G"] + (["q_design"] if self.options["with_fm"] else [])
        key = tuple(np.asarray(inputs[k]).tobytes() for k in names)
        if self._key != key:
            check_inputs(self, inputs, names)
            pencil = self._iface.pencil(inputs)
            G = np.asarray(inputs["G"]).real.copy()
            o = self.options
            res = flutter(o["model"], o["q_max"], G=G, n_q=o["n_q"], pencil=pencil)
            w = o["omega_ref"] if o["omega_ref"] is not None else reference_frequency(o["model"].Ms, o["model"].Ks)
            self.result, self._start, self._key = res, start_instability(res, w), key
        return self.result, self._start

    def compute(self, inputs, outputs):
        res, start = self._solve(inputs)
        q_max = self.options["q_max"]
        if start is not None:  # an elastic root unstable as q -> 0: no flutter point, FM from its damping
            outputs["q_f"] = outputs["q_div"] = outputs["q_inst"] = 0.0
            outputs["omega_f"] = abs(next(lam for lam, rigid in res.unstable_roots_at_start if not rigid).imag)
        else:
            found = res.q_f is not None and res.critical is not None
            outputs["q_f"] = res.q_f if found else q_max
            outputs["omega_f"] = res.omega_f if found else 0.0
            outputs["q_div"] = res.divergence_q if res.divergence is not None else q_max
            outputs["q_inst"] = min(outputs["q_f"][0], outputs["q_div"][0])
        if self.options["with_fm"]:
            if start is not None:
                outputs["FM"] = -1.0 - start[0]
            else:
                outputs["FM"] = (outputs["q_inst"] - inputs["q_design"]) / inputs["q_design"]

    def _crossing_partials(self, res, c, q: float) -> tuple[dict, dict]:
        """``dq/dA`` (Eq. 18) and ``domega/dA`` (Eq. 19) of the crossing ``c`` at ``q``, per input."""
        dp = pencil_eigen_derivatives(res.pencil, q, res.G, c.lam, c.x, c.y, at=self._iface.pattern)
        dq = dp["q"]
        d_q = {n: (-np.real(dp[n]) / dq.real).ravel() for n in self._wrt}
        d_w = {n: (dq.imag * d_q[n] + np.imag(dp[n]).ravel()) for n in self._wrt}
        return d_q, d_w

    def compute_partials(self, inputs, partials):
        res, start = self._solve(inputs)
        names = self._wrt
        zero = {n: 0.0 for n in names}
        d_f, d_w, d_d = zero, zero, zero
        if start is None and res.q_f is not None and res.critical is not None:
            d_f, d_w = self._crossing_partials(res, res.critical, res.q_f)
        if start is None and res.divergence is not None:
            d_d = self._crossing_partials(res, res.divergence, res.divergence_q)[0]
        # q_inst follows the lower of the two (as q_f follows the lower of two flutter mechanisms).
        flutter_lower = res.divergence is None or (res.q_f is not None and res.q_f <= res.divergence_q)
        d_i = d_f if flutter_lower else d_d
        for n in names:
            partials["q_f", n] = d_f[n]
            partials["omega_f", n] = d_w[n]
            partials["q_div", n] = d_d[n]
            partials["q_inst", n] = d_i[n]
        if not self.options["with_fm"]:
            return
        q_d = inputs["q_design"]
        start_d = self._iface.restrict(start[1]) if start is not None else None
        for n in names:
            # Unstable from the start: FM = -1 - sigma of the most unstable root (its Eq. 15 derivative).
            partials["FM", n] = -start_d[n] if start is not None else np.ravel(d_i[n]) / q_d
        if start is not None:
            partials["FM", "q_design"] = 0.0
        else:
            q_inst = res.q_inst if res.q_inst is not None else self.options["q_max"]
            partials["FM", "q_design"] = -q_inst / q_d**2
