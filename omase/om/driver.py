"""SteepestDescentDriver: the paper's design procedure (steepest descent, step halved when J rises)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
from openmdao.core.driver import Driver


class SteepestDescentDriver(Driver):
    """Steepest descent on one objective within the design-variable bounds.

    From the current point, step ``step`` (initially 0.01, in the design variables' driver-scaled
    units: :func:`~omase.om.group.problem_from_case` scales gains by ``gain_bound``, so the paper's 0.01
    rad/(rad/s) is ``0.01 / gain_bound``) along the negative normalised gradient, clipped to the bounds.
    A step that raises the objective is rejected: the design returns to the previous point and the step is halved (the
    paper's rule, which is also how it recovers from a change of flutter mechanism). Stops when the
    step falls below ``step_tol``, the projected gradient below ``grad_tol``, or after ``maxiter``
    iterations. Every evaluated point is recorded through the driver's recorders; ``history``
    holds (iteration, x, objective, step, accepted, expected), ``expected`` being the first-order
    prediction of the objective from the gradient at the point stepped from (the paper's Fig. 9).

    ``message`` says why it stopped; ``result.success`` is True only for a converged descent (a step or
    a projected gradient below its tolerance after the design moved), never for a start it could not
    leave, and never for a final design that fails ``final_check`` (problem_from_case: unstable at q_d). With
    option ``check`` every accepted design is checked (the exact frequency-domain check of
    :mod:`omase.om.verified`) and a failed check stops the driver, so the caller can refit and go on.
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.supports["optimization"] = True
        self.supports["inequality_constraints"] = False
        self.supports["equality_constraints"] = False
        self.supports["two_sided_constraints"] = False
        self.supports["linear_constraints"] = False
        self.supports["multiple_objectives"] = False
        self.supports["integer_design_vars"] = False
        self.supports["distributed_design_vars"] = False
        self.supports["simultaneous_derivatives"] = False
        self.supports["active_set"] = False
        self.supports._read_only = True
        self.history: list[tuple[int, np.ndarray, float, float, bool, float]] = []

    def _declare_options(self):
        self.options.declare(
            "step", types=float, default=0.01, lower=0.0, desc="initial step length, driver-scaled (default 0.01)"
        )
        self.options.declare("step_tol", types=float, default=1e-4, lower=0.0, desc="stop when the step is smaller")
        self.options.declare("grad_tol", types=float, default=1e-10, lower=0.0, desc="stop on a smaller gradient")
        self.options.declare("maxiter", types=int, default=50, lower=0, desc="maximum iterations")
        self.options.declare("disp", types=bool, default=True, desc="print one line per iteration")
        self.options.declare(
            "check",
            default=None,
            allow_none=True,
            desc="callable(problem) -> (ok, message) run on every accepted design (e.g. the exact check of "
            "omase.om.verified); a failed check stops the driver with that message",
        )
        self.options.declare(
            "final_check",
            default=None,
            allow_none=True,
            desc="callable(problem) -> (ok, message) run on the final design; a failure makes the run a failure "
            "with that message (problem_from_case sets it to the design's stability at q_d)",
        )

    # Through the Problem, System and Driver interfaces OpenMDAO documents (design variables, totals, recording).

    def _dvs(self) -> dict:
        return self._problem().model.get_design_vars(recurse=True, get_sizes=True)

    def _flat(self):
        vals = self.get_design_var_values(driver_scaling=True)
        return np.concatenate([np.atleast_1d(vals[n]).ravel() for n in self._dvs()])

    def _set(self, x):
        i = 0
        for name, meta in self._dvs().items():
            n = meta["size"]
            scaler = 1.0 if meta.get("total_scaler") is None else meta["total_scaler"]
            adder = 0.0 if meta.get("total_adder") is None else meta["total_adder"]
            # OpenMDAO's interface for driver subclasses (its public set_design_var is deprecated for drivers); it
            # takes the model's (unscaled) value: x is driver-scaled, (v + adder) * scaler.
            self._set_design_var(name, x[i : i + n] / scaler - adder)
            i += n

    def _bounds(self):
        """The bounds in the driver's scaling (OpenMDAO keeps them unscaled: ``(v + total_adder) total_scaler``)."""
        from .optimality import scaled_bounds

        dvs = self._dvs().values()
        lo = [scaled_bounds(m, "lower", m["size"], -np.inf) for m in dvs]
        hi = [scaled_bounds(m, "upper", m["size"], np.inf) for m in dvs]
        return np.concatenate(lo), np.concatenate(hi)

    def _evaluate(self):
        """The objective at the current design, or inf where the model refuses it (an ``AnalysisError``: a trial
        step is then rejected like one that raises the objective)."""
        prob = self._problem()
        self.iter_count += 1
        self.result.model_evals += 1
        try:
            prob.model.run_solve_nonlinear()
        except om.AnalysisError as exc:
            self.analysis_error = str(exc)
            return np.inf
        self.record_iteration()
        return float(next(iter(self.get_objective_values(driver_scaling=True).values()))[0])

    def _gradient(self):
        prob = self._problem()
        obj = next(iter(prob.model.get_objectives(recurse=True)))
        dvs = list(self._dvs())
        self.result.deriv_evals += 1
        tot = prob.compute_totals(of=[obj], wrt=dvs, return_format="flat_dict", driver_scaling=True)
        return np.concatenate([np.atleast_1d(tot[obj, d]).ravel() for d in dvs])

    def run(self):
        self.result.reset()
        self.iter_count = 0
        self.history = []
        self.message = ""
        self.analysis_error = ""
        self.stopped_by_check = False
        if not self._problem().model.get_objectives(recurse=True):
            return self._fail("no objective: add one with add_objective")
        lo, hi = self._bounds()
        x = np.clip(self._flat(), lo, hi)
        self._set(x)
        J = self._evaluate()
        if not np.isfinite(J):
            return self._fail(f"the start design cannot be analysed: {self.analysis_error or 'J is not finite'}")
        step = self.options["step"]
        self.last_step = step
        self.history.append((0, x.copy(), J, step, True, J))
        check = self.options["check"]
        if check is not None:
            ok, why = check(self._problem())
            if not ok:
                return self._stop(x, False, f"the start design fails the check: {why}", by_check=True)
        g = self._gradient()
        moved = False
        for it in range(1, self.options["maxiter"] + 1):
            # Projected gradient: components pushing out of an active bound do not count.
            gp = g.copy()
            gp[(x <= lo) & (g > 0)] = 0.0
            gp[(x >= hi) & (g < 0)] = 0.0
            gnorm = np.linalg.norm(gp)
            if not np.isfinite(gnorm):
                return self._stop(x, False, "the gradient of the objective is not finite")
            if gnorm <= self.options["grad_tol"]:
                if moved:
                    return self._stop(x, True, "projected gradient below grad_tol (a stationary point)")
                return self._stop(
                    x,
                    False,
                    "the objective has no slope at the start design (zero projected gradient): nothing to descend; "
                    "an objective held at a floor (e.g. an unstable design) or every variable at a bound",
                )
            x_new = np.clip(x - step * gp / gnorm, lo, hi)
            self._set(x_new)
            J_new = self._evaluate()
            accepted = bool(np.isfinite(J_new) and J_new <= J)
            self.history.append((it, x_new.copy(), J_new, step, accepted, float(J + g @ (x_new - x))))
            if self.options["disp"]:
                print(
                    f"steepest descent {it:3d}: J = {J_new:.6g} step = {step:.3g} "
                    f"{'accepted' if accepted else 'rejected, step halved'}"
                )
            if accepted:
                x, J = x_new, J_new
                moved = True
                if check is not None:
                    ok, why = check(self._problem())
                    if not ok:
                        return self._stop(x, False, f"accepted design fails the check: {why}", by_check=True)
                g = self._gradient()
            else:
                step *= 0.5
                self.last_step = step
                self._set(x)
                if step < self.options["step_tol"]:
                    if moved:
                        return self._stop(x, True, "step below step_tol (no smaller step lowers the objective)")
                    return self._stop(x, False, "no step lowered the objective from the start design")
        return self._stop(x, False, f"iteration limit ({self.options['maxiter']}) reached")

    def _fail(self, message: str) -> bool:
        """A run that could not start: a failure with the message, no traceback."""
        self.result.success = False
        self.result.exit_status = "FAIL"
        self.message = message
        return True

    def _stop(self, x, success: bool, message: str, by_check: bool = False) -> bool:
        """Leave the model at the best point and report: the failure flag OpenMDAO expects, the message (with the
        final check's, when it fails: a descent that ends at an unstable design is not a success)."""
        self._set(x)
        self._evaluate()
        final = self.options["final_check"]
        if final is not None and not by_check:
            ok, why = final(self._problem())
            if not ok:
                success, message = False, f"{message}; {why}"
        self.result.success = bool(success)
        self.result.exit_status = "SUCCESS" if success else "FAIL"
        self.message = message
        self.stopped_by_check = by_check
        return not success
