"""SteepestDescentDriver: the paper's design procedure (steepest descent, step halved when J rises)."""

from __future__ import annotations

import numpy as np
import openmdao.api as om
from openmdao.core.driver import Driver

from ..descent import descent_step, merit
from .optimality import scalar_constraints, scaled_bounds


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

    With constraints (``add_constraint``: the clearance requirements, say) the trial step is the constrained
    steepest-descent step of :func:`omase.descent.descent_step`, the one closest to the paper's step that meets the
    linearised constraints (Rosen's gradient projection, with a restoring part for a violated requirement that
    halves with the step); it stops also when that step is shorter than ``step_tol``. A trial step is accepted
    when it lowers the exact penalty merit of :func:`omase.descent.merit` (J itself when every constraint holds);
    ``history`` then holds J, and ``expected`` its first-order prediction. Without constraints: the paper's rule.

    ``message`` says why it stopped; ``result.success`` is True only for a converged descent (a step or
    a projected gradient below its tolerance after the design moved), never for a start it could not
    leave, and never for a final design that fails ``final_check`` (problem_from_case: unstable at q_d). With
    option ``check`` every accepted design is checked (the exact frequency-domain check of
    :mod:`omase.om.verified`) and a failed check stops the driver, so the caller can refit and go on.
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.supports["optimization"] = True
        self.supports["inequality_constraints"] = True
        self.supports["equality_constraints"] = True
        self.supports["two_sided_constraints"] = False
        self.supports["linear_constraints"] = False
        self.supports["multiple_objectives"] = False
        self.supports["integer_design_vars"] = False
        self.supports["distributed_design_vars"] = False
        self.supports["simultaneous_derivatives"] = False
        self.supports["active_set"] = False
        self.supports._read_only = True
        self.history: list[tuple[int, np.ndarray, float, float, bool, float]] = []
        self._terms = None  # the constraints in c >= 0 form, read at the start of a run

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
        """The objective's gradient and the constraints' Jacobian (``c >= 0`` form, one row per scalar)."""
        prob = self._problem()
        obj = next(iter(prob.model.get_objectives(recurse=True)))
        cons = self._constraints()
        dvs = list(self._dvs())
        self.result.deriv_evals += 1
        tot = prob.compute_totals(of=[obj, *cons], wrt=dvs, return_format="flat_dict", driver_scaling=True)

        def row(name):
            return np.hstack([np.atleast_2d(tot[name, d]) for d in dvs])

        g = row(obj).ravel()
        rows = [sign * row(name)[k] for name, k, sign, _, _ in self._constraint_terms()]
        return g, (np.array(rows) if rows else np.zeros((0, g.size)))

    def _constraints(self) -> dict:
        return self._problem().model.get_constraints(recurse=True)

    def _constraint_terms(self) -> list[tuple[str, int, float, float, bool]]:
        """One (name, element, sign, bound, equality) per scalar requirement, in the driver's scaling, so that
        ``sign * (value - bound) >= 0`` (equalities: ``value - bound = 0``); read once per run."""
        if self._terms is None:
            self._terms = []
            for name, k, eq, lo, hi in scalar_constraints(self._constraints()):
                if eq is not None:
                    self._terms.append((name, k, 1.0, eq, True))
                    continue
                if lo is not None:
                    self._terms.append((name, k, 1.0, lo, False))
                if hi is not None:
                    self._terms.append((name, k, -1.0, hi, False))
        return self._terms

    def _constraint_values(self) -> tuple[np.ndarray, np.ndarray]:
        """The requirements at the current design in ``c >= 0`` form (equalities ``h = 0``) and which are equalities."""
        terms = self._constraint_terms()
        if not terms:
            return np.zeros(0), np.zeros(0, bool)
        vals = self.get_constraint_values(driver_scaling=True)
        c = [sign * (float(np.ravel(vals[name])[k]) - bound) for name, k, sign, bound, _ in terms]
        return np.array(c), np.array([t[4] for t in terms])

    def _trial(self, x, g, A, c, eq, lo, hi, step):
        """The trial step and the merit weight: the paper's projected gradient step without constraints, the
        constrained steepest-descent step of :func:`omase.descent.descent_step` with them (bounds included)."""
        if c.size == 0:
            gp = g.copy()
            gp[(x <= lo) & (g > 0)] = 0.0  # components pushing out of an active bound do not count
            gp[(x >= hi) & (g < 0)] = 0.0
            gnorm = np.linalg.norm(gp)
            return (-step * gp / gnorm if gnorm > 0 else gp), gnorm, 0.0
        n = x.size
        if not np.linalg.norm(g):
            return np.zeros(n), 0.0, self._mu
        fin_lo, fin_hi = np.flatnonzero(np.isfinite(lo)), np.flatnonzero(np.isfinite(hi))
        cb = np.concatenate([c, x[fin_lo] - lo[fin_lo], hi[fin_hi] - x[fin_hi]])
        Ab = np.vstack([A, np.eye(n)[fin_lo], -np.eye(n)[fin_hi]])
        eqb = np.concatenate([eq, np.zeros(fin_lo.size + fin_hi.size, bool)])
        st = descent_step(g, cb, Ab, step, eqb)
        self._mu = max(self._mu, st.mu)  # never smaller during a run: the merit then falls monotonically
        # The slope left after the requirements (|delta| / s |grad f|): the projected gradient's norm.
        return st.delta, float(np.linalg.norm(st.delta) / step * np.linalg.norm(g)), self._mu

    def run(self):
        self.result.reset()
        self._terms = None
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
        g, A = self._gradient()
        c, eq = self._constraint_values()
        self._mu = 0.0
        moved = False
        for it in range(1, self.options["maxiter"] + 1):
            if not (np.all(np.isfinite(g)) and np.all(np.isfinite(A))):
                return self._stop(x, False, "the gradient of the objective or of a constraint is not finite")
            delta, slope, mu = self._trial(x, g, A, c, eq, lo, hi, step)
            if slope <= self.options["grad_tol"]:
                if moved:
                    return self._stop(x, True, "projected gradient below grad_tol (a stationary point)")
                return self._stop(
                    x,
                    False,
                    "the objective has no slope at the start design (zero projected gradient): nothing to descend; "
                    "an objective held at a floor (e.g. an unstable design) or every variable at a bound",
                )
            if np.linalg.norm(delta) < self.options["step_tol"]:  # the requirements leave (almost) no step
                if moved:
                    return self._stop(
                        x, True, "the step the constraints leave is below step_tol (a constrained minimum)"
                    )
                return self._stop(x, False, "the constraints leave no step from the start design")
            x_new = np.clip(x + delta, lo, hi)
            self._set(x_new)
            J_new = self._evaluate()
            c_new = self._constraint_values()[0] if np.isfinite(J_new) else c
            phi, phi_new = merit(J, c, mu, eq), merit(J_new, c_new, mu, eq)
            accepted = bool(np.isfinite(phi_new) and phi_new <= phi)
            self.history.append((it, x_new.copy(), J_new, step, accepted, float(J + g @ (x_new - x))))
            if self.options["disp"]:
                print(
                    f"steepest descent {it:3d}: J = {J_new:.6g} step = {step:.3g} "
                    f"{'accepted' if accepted else 'rejected, step halved'}"
                )
            if accepted:
                x, J, c = x_new, J_new, c_new
                moved = True
                if check is not None:
                    ok, why = check(self._problem())
                    if not ok:
                        return self._stop(x, False, f"accepted design fails the check: {why}", by_check=True)
                g, A = self._gradient()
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
