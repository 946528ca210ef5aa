"""FlutterComp: plant pencil and gains -> q_f, omega_f and the flutter margin FM (Eq. 10, 18-19)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..stability.damping import reference_frequency
from ..stability.flutter import flutter, start_instability
from ..statespace import PENCIL_ARRAYS, ASEModel, pencil_eigen_derivatives
from .checks import declare_eig_checks
from .statespace import pencil_shapes


def nonempty_inputs(model: ASEModel) -> list[str]:
    """The pencil arrays and ``G`` that have entries (an open-loop model has no B, Cv, Ca, G: OpenMDAO refuses
    partials with respect to an input of size 0)."""
    shapes = {**pencil_shapes(model), "G": np.shape(model.G)}
    return [n for n in [*PENCIL_ARRAYS, "G"] if int(np.prod(shapes[n])) > 0]


def check_inputs(comp: om.ExplicitComponent, inputs, names) -> None:
    """Refuse what cannot be analysed with an AnalysisError naming the input (a driver then backs off): NaN or
    infinite entries, a design dynamic pressure that is not positive."""
    for n in names:
        v = np.asarray(inputs[n])
        if v.size and not np.all(np.isfinite(v)):
            raise om.AnalysisError(f"{comp.pathname}: input {n!r} has NaN or infinite entries")
    if "q_design" in names:
        q = float(np.real(inputs["q_design"][0]))
        if not q > 0:
            raise om.AnalysisError(f"{comp.pathname}: input 'q_design' must be positive, got {q:g}")


def pencil_of(model: ASEModel, inputs):
    """The model's pencil with the component's input arrays."""
    return model.pencil().with_arrays(**{k: inputs[k] for k in PENCIL_ARRAYS})


class FlutterComp(om.ExplicitComponent):
    """Lowest flutter crossing of the closed loop in (0, q_max].

    Partials by Eq. 18-19 from one eigen-triplet: ``dq_f/dA = -Re(dlambda/dA)/Re(dlambda/dq)``
    for every entry A of the pencil arrays and gains. When there is no flutter below ``q_max``,
    ``q_f`` is reported as ``q_max`` (a lower bound, documented saturation) with zero partials; when an
    elastic root is unstable already at the smallest q (a loop unstable without airflow), ``q_f`` is 0 and
    ``FM = -1 - sigma`` with ``sigma = Re(lambda)/sqrt(|lambda|^2 + omega_ref^2)`` of the most unstable root
    (:func:`omase.stability.flutter.start_instability`): FM is continuous where the flutter point reaches q -> 0
    and its gradient points back to stability.
    """

    def initialize(self):
        self.options.declare("model", types=ASEModel, recordable=False)
        self.options.declare("q_max", types=float, desc="top of the q range searched")
        self.options.declare("n_q", types=int, default=61, desc="initial sweep points")
        self.options.declare("q_units", default=None, allow_none=True)
        self.options.declare("g_units", default=None, allow_none=True, desc="units of the gains")
        self.options.declare("with_fm", types=bool, default=True, desc="also FM = (q_f - q_d)/q_d (Eq. 10)")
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
        for name, shape in pencil_shapes(m).items():
            self.add_input(name, shape=shape, desc=f"pencil array {name}")
        self.add_input("G", val=m.G, units=self.options["g_units"], desc="control gains (actuators x sensors)")
        self.add_output("q_f", val=1.0, units=qu, desc="flutter dynamic pressure")
        self.add_output("omega_f", val=1.0, units="rad/s", desc="flutter frequency")
        self._wrt = nonempty_inputs(m)
        self.declare_partials(["q_f", "omega_f"], self._wrt)
        if self.options["with_fm"]:
            self.add_input("q_design", val=1.0, units=qu, desc="design dynamic pressure")
            self.add_output("FM", val=0.0, desc="flutter margin (q_f - q_d)/q_d")
            self.declare_partials("FM", [*self._wrt, "q_design"])
        declare_eig_checks(self, m)
        self._cache = None

    def _solve(self, inputs):
        key = tuple(np.asarray(inputs[k]).tobytes() for k in list(PENCIL_ARRAYS) + ["G"])
        if self._cache is None or self._cache[0] != key:
            check_inputs(self, inputs, [*PENCIL_ARRAYS, "G"] + (["q_design"] if self.options["with_fm"] else []))
            pencil = pencil_of(self.options["model"], inputs)
            G = np.asarray(inputs["G"]).real.copy()
            o = self.options
            res = flutter(o["model"], o["q_max"], G=G, n_q=o["n_q"], pencil=pencil)
            w = o["omega_ref"] if o["omega_ref"] is not None else reference_frequency(o["model"].Ms, o["model"].Ks)
            self._cache = (key, res, start_instability(res, w))
        return self._cache[1], self._cache[2]

    def compute(self, inputs, outputs):
        res, start = self._solve(inputs)
        found = res.q_f is not None and res.critical is not None
        if start is not None:  # an elastic root unstable as q -> 0: no flutter point, FM from its damping
            outputs["q_f"] = 0.0
            outputs["omega_f"] = abs(next(lam for lam, rigid in res.unstable_roots_at_start if not rigid).imag)
        else:
            outputs["q_f"] = res.q_f if found else self.options["q_max"]
            outputs["omega_f"] = res.omega_f if found else 0.0
        if self.options["with_fm"]:
            if start is not None:
                outputs["FM"] = -1.0 - start[0]
            else:
                outputs["FM"] = (outputs["q_f"] - inputs["q_design"]) / inputs["q_design"]

    def compute_partials(self, inputs, partials):
        res, start = self._solve(inputs)
        names = self._wrt
        with_fm = self.options["with_fm"]
        if start is not None or res.q_f is None or res.critical is None:
            for n in names:
                partials["q_f", n] = 0.0
                partials["omega_f", n] = 0.0
                if with_fm:
                    # Unstable from the start: FM = -1 - sigma of the most unstable root (its Eq. 15 derivative);
                    # no flutter below q_max: q_f is held at q_max (a documented saturation, FM's slope 0).
                    partials["FM", n] = (-np.ravel(start[1][n])) if start is not None else 0.0
            if with_fm:
                partials["FM", "q_design"] = (
                    0.0 if start is not None else -self.options["q_max"] / inputs["q_design"] ** 2
                )
            return
        c = res.critical
        dp = pencil_eigen_derivatives(res.pencil, res.q_f, res.G, c.lam, c.x, c.y)
        dq = dp["q"]
        for n in names:
            dqf = -np.real(dp[n]) / dq.real  # Eq. 18
            partials["q_f", n] = dqf.ravel()
            partials["omega_f", n] = (dq.imag * dqf + np.imag(dp[n])).ravel()  # Eq. 19
            if with_fm:
                partials["FM", n] = dqf.ravel() / inputs["q_design"]
        if with_fm:
            partials["FM", "q_design"] = -res.q_f / inputs["q_design"] ** 2
