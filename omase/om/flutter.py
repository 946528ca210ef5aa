"""The flutter components: plant pencil and gains -> the lowest instability and the flutter margin FM (Eq. 10,
18-19), at the case's V over q (FlutterComp) or at a density over V (MatchedFlutterComp)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..stability.damping import reference_frequency
from ..stability.flutter import flutter, matched_crossing_derivatives, matched_flutter, start_instability
from ..statespace import ASEModel, pencil_eigen_derivatives
from .checks import check_inputs, declare_eig_checks
from .pencil import add_pencil_and_gain_inputs

OMEGA_REF_DESC = (
    "rad/s: the damping indicator of a design unstable from the start is Re/sqrt(|lambda|^2 + omega_ref^2) "
    "(default: a tenth of the lowest elastic frequency)"
)


class _InstabilityComp(om.ExplicitComponent):
    """What both flutter components share: the pencil inputs and G, the flutter margin ``FM`` from ``q_inst`` and
    ``q_design`` (or from the damping of a root unstable from the start), one solution per set of inputs."""

    def initialize(self):
        self.options.declare("model", types=ASEModel, recordable=False)
        self.options.declare("q_max", types=float, desc="top of the q range searched (units of q_units)")
        self.options.declare("q_units", default=None, allow_none=True, desc="units of q (default none)")
        self.options.declare("g_units", default=None, allow_none=True, desc="units of the gains (default none)")
        self.options.declare("with_fm", types=bool, default=True, desc="also FM = (q_inst - q_d)/q_d (Eq. 10)")
        self.options.declare("omega_ref", types=float, default=None, allow_none=True, desc=OMEGA_REF_DESC)

    def _add_pencil_inputs(self) -> None:
        self._iface = add_pencil_and_gain_inputs(self)
        self._wrt = self._iface.wrt

    def _add_margin(self) -> None:
        """FM and q_design (when asked), the partials declared, the check options set."""
        self.declare_partials(self._outs, self._wrt)
        if self.options["with_fm"]:
            # No default that could pass for a design dynamic pressure: NaN until it is set (refused by name).
            self.add_input("q_design", val=np.nan, units=self.options["q_units"], desc="design dynamic pressure")
            self.add_output("FM", val=0.0, desc="flutter margin (q_inst - q_d)/q_d")
            # The margin of each mechanism: FM = min(FM_f, FM_div) has a kink where the two meet, and an optimum
            # there is a smooth one only with each as its own constraint (DesignSpec.fm_bound).
            self.add_output("FM_f", val=0.0, desc="flutter margin of the flutter crossing alone (q_f - q_d)/q_d")
            self.add_output("FM_div", val=0.0, desc="margin of the zero-frequency crossing alone (q_div - q_d)/q_d")
            self.declare_partials(["FM", "FM_f", "FM_div"], [*self._wrt, "q_design"])
        declare_eig_checks(self, self.options["model"])
        self._key = None
        self.result = None
        self._start = None

    def _new_key(self, inputs):
        """The inputs' key (the inputs checked) when they differ from the last solution's, else None; a subclass
        stores it in ``_key`` once its solution succeeded."""
        names = [*self._iface.names, "G"] + (["q_design"] if self.options["with_fm"] else [])
        key = tuple(np.asarray(inputs[k]).tobytes() for k in names)
        if self._key == key:
            return None
        check_inputs(self, inputs, names)
        return key

    def _omega_ref(self) -> float:
        o = self.options
        return o["omega_ref"] if o["omega_ref"] is not None else reference_frequency(o["model"].Ms, o["model"].Ks)

    @staticmethod
    def _start_omega(res) -> float:
        """The frequency of the elastic root unstable from the start (the flutter frequency reported then)."""
        return abs(next(lam for lam, rigid in res.unstable_roots_at_start if not rigid).imag)

    @staticmethod
    def _flutter_lower(res) -> bool:
        """Whether q_inst is the flutter crossing's (else the divergence's), as q_f follows the lower of two flutter
        mechanisms."""
        return res.divergence is None or (res.q_f is not None and res.q_f <= res.divergence_q)

    def _q_values(self, res) -> dict:
        """``q_f``, ``q_div`` and ``q_inst`` as the outputs give them (no crossing below q_max: q_max)."""
        q_max = self.options["q_max"]
        found = res.q_f is not None and res.critical is not None
        q = {"q_f": res.q_f if found else q_max, "q_div": res.divergence_q if res.divergence is not None else q_max}
        return q | {"q_inst": min(q["q_f"], q["q_div"])}

    _FM_OF = (("FM", "q_inst"), ("FM_f", "q_f"), ("FM_div", "q_div"))  # each margin and the q it is made of

    def _fm(self, inputs, outputs, start) -> None:
        if self.options["with_fm"]:
            for fm, q in self._FM_OF:
                if start is not None:
                    outputs[fm] = -1.0 - start[0]
                else:
                    outputs[fm] = (outputs[q] - inputs["q_design"]) / inputs["q_design"]

    def _fm_partials(self, inputs, partials, outputs: dict, start, d_q: dict) -> None:
        """The margins' partials: ``d q / q_d`` of each (``outputs``: the q values as computed, ``d_q``: their
        partials by output name), or (unstable from the start) minus the root's damping derivative."""
        if not self.options["with_fm"]:
            return
        q_d = inputs["q_design"]
        start_d = self._iface.restrict(start[1]) if start is not None else None
        for fm, q in self._FM_OF:
            for n in self._wrt:
                # Unstable from the start: FM = -1 - sigma of the most unstable root (its Eq. 15 derivative).
                partials[fm, n] = -start_d[n] if start is not None else np.ravel(d_q[q][n]) / q_d
            partials[fm, "q_design"] = 0.0 if start is not None else -outputs[q] / q_d**2


class FlutterComp(_InstabilityComp):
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
        super().initialize()
        self.options.declare("n_q", types=int, default=61, desc="initial sweep points (default 61)")

    def setup(self):
        qu = self.options["q_units"]
        self._add_pencil_inputs()
        self.add_output("q_f", val=1.0, units=qu, desc="flutter dynamic pressure (omega > 0)")
        self.add_output("omega_f", val=1.0, units="rad/s", desc="flutter frequency")
        self.add_output("q_div", val=1.0, units=qu, desc="lowest zero-frequency instability (divergence)")
        self.add_output("q_inst", val=1.0, units=qu, desc="lowest instability of any kind, min(q_f, q_div)")
        self._outs = ["q_f", "omega_f", "q_div", "q_inst"]
        self._add_margin()

    def _solve(self, inputs):
        key = self._new_key(inputs)
        if key is not None:
            pencil = self._iface.pencil(inputs)
            G = np.asarray(inputs["G"]).real.copy()
            o = self.options
            res = flutter(o["model"], o["q_max"], G=G, n_q=o["n_q"], pencil=pencil)
            self.result, self._start, self._key = res, start_instability(res, self._omega_ref()), key
        return self.result, self._start

    def compute(self, inputs, outputs):
        res, start = self._solve(inputs)
        if start is not None:  # an elastic root unstable as q -> 0: no flutter point, FM from its damping
            outputs["q_f"] = outputs["q_div"] = outputs["q_inst"] = 0.0
            outputs["omega_f"] = self._start_omega(res)
        else:
            found = res.q_f is not None and res.critical is not None
            for k, v in self._q_values(res).items():
                outputs[k] = v
            outputs["omega_f"] = res.omega_f if found else 0.0
        self._fm(inputs, outputs, start)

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
        d_i = d_f if self._flutter_lower(res) else d_d
        for n in names:
            partials["q_f", n] = d_f[n]
            partials["omega_f", n] = d_w[n]
            partials["q_div", n] = d_d[n]
            partials["q_inst", n] = d_i[n]
        self._fm_partials(inputs, partials, self._q_values(res), start, {"q_f": d_f, "q_div": d_d, "q_inst": d_i})


class MatchedFlutterComp(_InstabilityComp):
    """Matched-point flutter at a density: the airspeed ``V_f`` at which the closed loop first loses stability as V
    rises with q = rho V^2 / 2 (what a p-k user reads off a V-g plot), ``q_f``, ``omega_f``, the lowest
    zero-frequency instability ``V_div``, ``q_div``, ``q_inst`` and ``FM = q_inst/q_d - 1``, from the same pencil
    inputs as :class:`FlutterComp`.

    Partials from one eigen-triplet of the crossing with the V-derivative of the pencil
    (:func:`omase.stability.flutter.matched_crossing_derivatives`: ``dV/dp = -Re(dlambda/dp)/Re(dlambda/dV)``,
    Eq. 18 with V in place of q). No crossing up to ``V_max = sqrt(2 q_max/rho)``: ``V_max`` and ``q_max`` (a lower
    bound, documented saturation) with zero partials. An elastic root unstable already at the smallest V: 0 and
    ``FM = -1 - sigma`` of the most unstable root there, as in :class:`FlutterComp`.
    """

    def initialize(self):
        super().initialize()
        self.options.declare("density", types=float, desc="air density (kg/m^3, or lbf*s**2/inch**4 in in-lb-s)")
        self.options.declare("n_v", types=int, default=61, desc="initial sweep points in V (default 61)")
        self.options.declare("v_units", default=None, allow_none=True, desc="units of V (default none)")

    def setup(self):
        qu, vu = self.options["q_units"], self.options["v_units"]
        self._add_pencil_inputs()
        self.add_output("V_f", val=1.0, units=vu, desc="matched-point flutter speed (omega > 0)")
        self.add_output("q_f", val=1.0, units=qu, desc="flutter dynamic pressure rho V_f^2 / 2")
        self.add_output("omega_f", val=1.0, units="rad/s", desc="flutter frequency")
        self.add_output("V_div", val=1.0, units=vu, desc="lowest zero-frequency instability speed (divergence)")
        self.add_output("q_div", val=1.0, units=qu, desc="its dynamic pressure rho V_div^2 / 2")
        self.add_output("q_inst", val=1.0, units=qu, desc="lowest instability of any kind, min(q_f, q_div)")
        self._outs = ["V_f", "q_f", "omega_f", "V_div", "q_div", "q_inst"]
        self._add_margin()
        self._pencil_at = None

    def _solve(self, inputs):
        key = self._new_key(inputs)
        if key is not None:
            values = {k: np.asarray(inputs[k]).copy() for k in self._iface.names}
            iface = self._iface

            def pencil_at(V: float, values=values):
                return iface.pencil(values, V)

            G = np.asarray(inputs["G"]).real.copy()
            o = self.options
            res = matched_flutter(o["model"], o["density"], o["q_max"], G=G, n_v=o["n_v"], pencil_at=pencil_at)
            V0 = float(res.sweep.t[0])  # the first point of the sweep in V: its pencil and rho V0^2 / 2
            start = start_instability(res, self._omega_ref(), pencil=pencil_at(V0), q=0.5 * o["density"] * V0 * V0)
            self.result, self._start, self._pencil_at, self._key = res, start, pencil_at, key
        return self.result, self._start

    def _V_max(self) -> float:
        return float(np.sqrt(2.0 * self.options["q_max"] / self.options["density"]))

    def compute(self, inputs, outputs):
        res, start = self._solve(inputs)
        if start is not None:
            for k in ("V_f", "q_f", "V_div", "q_div", "q_inst"):
                outputs[k] = 0.0
            outputs["omega_f"] = self._start_omega(res)
        else:
            found = res.V_f is not None and res.critical is not None
            outputs["V_f"] = res.V_f if found else self._V_max()
            outputs["omega_f"] = res.omega_f if found else 0.0
            outputs["V_div"] = float(res.divergence.t) if res.divergence is not None else self._V_max()
            for k, v in self._q_values(res).items():
                outputs[k] = v
        self._fm(inputs, outputs, start)

    def compute_partials(self, inputs, partials):
        res, start = self._solve(inputs)
        rho = self.options["density"]
        names = self._wrt
        zero = {n: 0.0 for n in names}
        dVf, dwf, dVd = zero, zero, zero
        pat = self._iface.pattern
        if start is None and res.V_f is not None and res.critical is not None:
            dVf, dwf = matched_crossing_derivatives(res, res.critical, self._pencil_at, at=pat)
        if start is None and res.divergence is not None:
            dVd = matched_crossing_derivatives(res, res.divergence, self._pencil_at, at=pat)[0]
        Vf = res.V_f if res.V_f is not None else 0.0
        Vd = float(res.divergence.t) if res.divergence is not None else 0.0
        flutter_lower = self._flutter_lower(res)
        d_q = {"q_f": {}, "q_div": {}, "q_inst": {}}
        for n in names:
            dqf, dqd = rho * Vf * np.ravel(dVf[n]), rho * Vd * np.ravel(dVd[n])  # q = rho V^2 / 2
            d_q["q_f"][n], d_q["q_div"][n] = dqf, dqd
            d_q["q_inst"][n] = dqf if flutter_lower else dqd
            partials["V_f", n] = np.ravel(dVf[n])
            partials["q_f", n] = dqf
            partials["omega_f", n] = np.ravel(dwf[n])
            partials["V_div", n] = np.ravel(dVd[n])
            partials["q_div", n] = dqd
            partials["q_inst", n] = d_q["q_inst"][n]
        self._fm_partials(inputs, partials, self._q_values(res), start, d_q)
