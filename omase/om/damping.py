"""Smooth stability constraints: KS of root damping over a q grid (DampingKSComp) and over perturbed loops at
q_d (MarginDampingKSComp)."""

from __future__ import annotations

import openmdao.api as om

from ..stability.damping import GM_REQ, N_Q, N_STEPS, PM_REQ, RHO, damping_ks, margin_damping_ks, reference_frequency
from ..statespace import ASEModel
from .at_design import AtDesignPressure
from .checks import declare_eig_checks

# The KS functions amplify eigenvalue round-off (exp and log of the aggregation): a larger directional step on Ca
# than the eigen default, still well inside the linear range (Cv's relative default serves).
KS_STEPS = {"Ca": 1e-9}


class _KSComp(AtDesignPressure, om.ExplicitComponent):
    """Pencil arrays, gains and q_d in, one KS output with analytic partials (the core function's)."""

    OUT = ""

    def initialize(self):
        self.options.declare("model", types=ASEModel, recordable=False)
        self.options.declare("rho", types=float, default=RHO, desc=f"KS aggregation parameter (default {RHO:g})")
        self.options.declare("q_units", default=None, allow_none=True, desc="units of q_design (default none)")
        self.options.declare("g_units", default=None, allow_none=True, desc="units of the gains (default none)")
        self.options.declare(
            "omega_ref",
            types=float,
            default=None,
            allow_none=True,
            desc="rad/s: below it a real root's indicator is Re(lambda)/omega_ref "
            "(default: a tenth of the lowest elastic frequency)",
        )

    def _omega_ref(self) -> float:
        o = self.options
        return o["omega_ref"] if o["omega_ref"] is not None else reference_frequency(o["model"].Ms, o["model"].Ks)

    def setup(self):
        m = self.options["model"]
        self.add_pencil_inputs()
        self.add_output(self.OUT, val=0.0, desc=self.__doc__.split("\n")[0])
        self.declare_partials(self.OUT, self._wrt)
        declare_eig_checks(self, m, KS_STEPS)

    def _solve(self, inputs):
        """The core DampingKS or MarginDampingKS (``result``)."""
        return self.solved(inputs, lambda P, G, q_d: self._ks(P, q_d, G))

    def compute(self, inputs, outputs):
        outputs[self.OUT] = self._solve(inputs).value

    def compute_partials(self, inputs, partials):
        d = self._iface.restrict(self._solve(inputs).derivatives)
        for n in self._wrt:
            partials[self.OUT, n] = d[n]


class DampingKSComp(_KSComp):
    """KS of the damping indicator over every root (oscillatory and real) at n_q dynamic pressures up to
    q_d (1 + fm_req).

    ``ks_damping`` (:func:`omase.stability.damping.damping_ks`) is a smooth stand-in for the constraint
    ``FM >= fm_req`` (FM from the lowest instability of any kind); constrain ``ks_damping <= -zeta_req``.
    Partials analytic (Eq. 15 per weighted root).
    """

    OUT = "ks_damping"

    def initialize(self):
        super().initialize()
        self.options.declare("fm_req", types=float, default=0.44, desc="flutter margin the grid covers (default 0.44)")
        self.options.declare("n_q", types=int, default=N_Q, desc=f"dynamic pressures in the grid (default {N_Q})")

    def _ks(self, pencil, q_d, G):
        o = self.options
        return damping_ks(pencil, q_d, G, fm_req=o["fm_req"], rho=o["rho"], n_q=o["n_q"], omega_ref=self._omega_ref())


class MarginDampingKSComp(_KSComp):
    """KS damping of the closed loop at q_d with each loop's gain scaled by +-gm_req dB and rotated by +-pm_req deg.

    ``ks_margins`` (:func:`omase.stability.damping.margin_damping_ks`) is the smooth, always-defined constraint for
    "every loop keeps GM >= gm_req and PM >= pm_req": constrain ``ks_margins <= -zeta_req`` (or ``<= 0``). It has a
    value and a continuous gradient where the margins of :class:`~omase.om.margins.MarginsComp` appear, vanish or
    saturate, and at unstable designs, where it is positive and its gradient points back to stability.
    """

    OUT = "ks_margins"

    def initialize(self):
        super().initialize()
        self.options.declare("loops", types=list, desc="(actuator, sensor) index pairs of the gains perturbed")
        self.options.declare("gm_req", types=float, default=GM_REQ, desc=f"gain margin covered, dB (default {GM_REQ})")
        self.options.declare(
            "pm_req", types=float, default=PM_REQ, desc=f"phase margin covered, deg (default {PM_REQ})"
        )
        self.options.declare(
            "n_steps", types=int, default=N_STEPS, desc=f"perturbations per direction and loop (default {N_STEPS})"
        )

    def _ks(self, pencil, q_d, G):
        o = self.options
        w = self._omega_ref()
        loops = [tuple(map(int, ij)) for ij in o["loops"]]
        return margin_damping_ks(
            pencil,
            q_d,
            G,
            loops,
            gm_req=o["gm_req"],
            pm_req=o["pm_req"],
            omega_ref=w,
            rho=o["rho"],
            n_steps=o["n_steps"],
        )
