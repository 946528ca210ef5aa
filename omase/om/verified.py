"""Designs that stay real: the optimise - verify - refit loop for any :func:`problem_from_case` problem.

An optimiser follows the state-space model, and so it follows any error of the rational approximation
to wherever that error pays most (measured: a 4-lag fit reported 5.4 psi for a design that flutters at
2.65 psi on the tabulated aerodynamics). :func:`optimise_verified` therefore

1. runs the driver on the state-space model (analytic partials as usual); with the paper's
   :class:`SteepestDescentDriver` every accepted design is checked against the exact frequency-domain
   solution as it is accepted (its ``check`` option), with any other driver the design it ends at;
2. when a design fails the check (its critical root moved to a reduced frequency the fit does not
   hold), refits the approximation with that design among the fit's conditions (its critical reduced
   frequencies get weighted points: :func:`omase.autofit.auto_fit`) and continues from that design;
3. when a verified design meets a constraint on the state space but misses the requirement on the exact
   values (by less than the check's tolerance: PM+ 0.055 deg short of 60 in the AFW-like structure study),
   runs the driver again from that design with the bound moved inward by the shortfall (and a little more,
   ``OFFSET_PAD``), at most ``max_offsets`` times: the requirements hold where the exact solution says, not
   where the approximation says;
4. stops when the final design is verified (and meets the requirements exactly, or the offsets are used up),
   after ``max_refits`` refits, or when no fit with up to the maximum number of lags holds at the design
   reached (the steepest descent then keeps its last verified design); it says which.

Every round is recorded in ``rounds``; the numerics are the core's (:mod:`omase.verification`,
:mod:`omase.autofit`): this module only reads the problem's values and calls them.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analysis import Q_UNITS, exact_margin_values
from ..analysis import design_record as record
from ..autofit import Condition, auto_fit
from ..fits import fit_settings, load_or_fit, stamp
from ..optimality import Optimality
from ..stability.flutter import flutter
from ..statespace import ASEModel, model_inputs, model_with_inputs
from ..verification import Verification, tolerance_of, unverified, verify
from .driver import SteepestDescentDriver
from .group import ASEDesignGroup, problem_from_case
from .optimality import driver_optimality
from .progress import ProgressRecorder, sink


def design_group(prob, group=None):
    """The :class:`~omase.om.group.ASEDesignGroup` of a problem: ``group`` itself (a group or its pathname), else
    the only one in the model, wherever it sits and whatever its name (an error names the ones found)."""
    if group is not None and not isinstance(group, str):
        return group
    if isinstance(group, str):
        return prob.model._get_subsystem(group) if group else prob.model
    found = [s for s in prob.model.system_iter(include_self=True, recurse=True, typ=ASEDesignGroup)]
    if len(found) != 1:
        names = ", ".join(s.pathname or "<model>" for s in found) or "none"
        raise ValueError(f"the problem has {len(found)} ASEDesignGroup(s) ({names}): pass group= to say which")
    return found[0]


def _val(prob, group, name: str) -> np.ndarray:
    """A group variable by its promoted name inside the group."""
    return np.array(prob.get_val(f"{group.pathname}.{name}" if group.pathname else name), float)


def design_model(prob, group=None) -> ASEModel:
    """The ASE model at the problem's current design: the case's model with the problem's structure,
    actuators, sensor rows and closed-loop gains ``G_closed``."""
    group = design_group(prob, group)
    m = group.options["model"]
    vals = {k: _val(prob, group, k) for k in model_inputs(m)}
    return model_with_inputs(m, vals).with_(G=_val(prob, group, "G_closed"))


def _results(group):
    """The state-space flutter and margins results the optimiser saw at the current point (the components'
    documented ``result``)."""
    fr = group.flutter.result
    mr = group.margins.result if hasattr(group, "margins") else None
    return fr, mr


def verify_design(prob, tolerance: dict | None = None, group=None) -> Verification:
    """The exact check of the problem's current design: its state-space q_f, omega_f and margins (the values
    the optimiser saw) against the frequency-domain solution of the case's tabulated Q(ik) at that design.
    Works on any problem holding one :class:`~omase.om.group.ASEDesignGroup` (``group`` says which of several)."""
    group = design_group(prob, group)
    case = group.options["case"]
    fr, mr = _results(group)
    model = design_model(prob, group)
    if fr is None:
        fr = flutter(model, group.options["q_max"])
    units = Q_UNITS.get(case.units, "") if case is not None else (group.options["q_units"] or "")
    return verify(model, fr, mr, tolerance_of(case, tolerance), q_unit=units)


def design_record(
    prob, study: str, design: str, v: Verification | None = None, optimality=None, group=None, **extra
) -> dict:
    """The problem's current design as a ``designs.json`` entry (state-space and exact values side by side,
    ``cleared`` by the rule of ``omase analyse``), with the structural variables when the problem has them and
    the ``optimality`` object of the driver's end (:class:`omase.optimality.Optimality`, or what
    :func:`optimise_verified` returned). ``group``: which ASEDesignGroup, in a problem of several."""
    v = verify_design(prob, group=group) if v is None else v
    group = design_group(prob, group)
    fr, mr = _results(group)
    vals = design_values(prob)
    if "p_struct" in vals:
        extra = {"p_struct": vals["p_struct"].tolist(), **extra}
    m = group.options["model"]
    if "law" in vals and m.law is not None:
        names = [n for n, _, _ in m.law.parameters([a.surface for a in m.actuators], [x.name for x in m.sensors])]
        extra = {"law": dict(zip(names, vals["law"].tolist())), **extra}
        comp = getattr(group, "structure", None)
        if comp is not None and "basis" in comp.options:
            extra["struct_names"] = list(comp.options["basis"].names)
    if optimality is not None:
        extra["optimality"] = optimality.to_json() if hasattr(optimality, "to_json") else dict(optimality)
    case = group.options["case"]
    unit = Q_UNITS.get(case.units, "") if case is not None else (group.options["q_units"] or "")
    q_d = float(_val(prob, group, "q_design")[0])
    return record(
        study, design, design_model(prob, group), fr, mr, v, group.options["q_max"], unit, q_design=q_d, **extra
    )


def design_condition(prob, label: str, group=None) -> Condition:
    """The problem's current design as a condition of the automatic fit (gains, structure, loops, q_d; the density of
    a matched-point group). ``group``: which ASEDesignGroup, in a problem of several."""
    group = design_group(prob, group)
    m = design_model(prob, group)
    q_d = float(_val(prob, group, "q_design")[0])
    spec = group.options["spec"]
    return Condition(
        label,
        np.array(m.G, float),
        group.options["q_max"],
        None if spec is None else spec.density,
        q_d,
        np.array(m.Ms, float),
        np.array(m.Ks, float),
        np.array(m.Mc, float),
        [tuple(map(int, ij)) for ij in group.loops],
        m.law,
        np.array(m.Bs, float),
    )


def design_values(prob) -> dict[str, np.ndarray]:
    """The design-variable inputs at the current point (to start the next round from)."""
    out = {"G": np.array(prob.get_val("G"), float)}
    for name in ("p_struct", "law"):
        try:
            out[name] = np.array(prob.get_val(name), float)
        except KeyError:
            pass
    return out


@dataclass
class Round:
    """One optimisation on one fit: the fit used, why the round ended, the check of its last design."""

    index: int
    n_lags: int
    k_max: float | None
    start: dict
    end: dict
    message: str
    verified: bool
    problems: list[str]
    refit: str | None = None  # why the next round refits
    offset: str | None = None  # why the next round designs to bounds shifted by an exact shortfall


@dataclass
class VerifiedOptimisation:
    """The outcome: the last round's problem (at its final design), every round, the final check."""

    problem: object
    driver: object
    rounds: list[Round]
    verification: Verification
    rfa: object
    verified: bool
    message: str
    drivers: list = field(default_factory=list)
    optimality: object = None  # omase.optimality.Optimality of the final design (first-order conditions)

    def history_lines(self) -> list[str]:
        """One line per round, for reports and logs."""
        out = []
        for r in self.rounds:
            state = "verified" if r.verified else f"NOT verified ({len(r.problems)} disagreement(s))"
            kmax = "" if r.k_max is None else f", k <= {r.k_max:.3g}"
            line = f"round {r.index}: fit with {r.n_lags} lags{kmax}; driver: {r.message}; final design {state}"
            if r.refit:
                line += f"; refit: {r.refit}"
            if r.offset:
                line += f"; {r.offset}"
            out.append(line)
        return out


def exact_constraint_values(prob, v: Verification, names, group=None) -> dict[str, np.ndarray]:
    """The exact counterpart of each constraint output that has one, in the output's shape (NaN where the exact
    solution has none, e.g. a margin that does not exist): ``FM`` from the exact lowest instability of any kind,
    the margins (``gm_pos_db`` ...) per loop of the group from the exact check of that loop."""
    group = design_group(prob, group)
    m = group.options["model"]
    by = exact_margin_values(v)  # per loop (actuator, sensor): the exact value of each margin
    out = {}
    for name in names:
        if name == "FM":
            q_d = float(_val(prob, group, "q_design")[0])
            q = v.exact.q_inst if v.exact is not None else v.q_f_exact
            out[name] = np.array([np.nan if q is None else (q - q_d) / q_d])
        elif name in ("gm_pos_db", "gm_neg_db", "pm_pos_deg", "pm_neg_deg"):
            vals = [by.get((m.actuators[int(i)].surface, m.sensors[int(j)].name), {}).get(name) for i, j in group.loops]
            out[name] = np.array([np.nan if x is None else float(x) for x in vals])
    return out


# A bound shifted by an exact shortfall gets this much more (relative to the bound, or absolute for a zero bound):
# the state space - exact difference moves a little with the design, and a design meant to sit on the requirement
# must not miss it by round-off.
OFFSET_PAD = 1e-3
FEASIBLE = 1e-6  # relative: a state-space value this close to its bound meets it (SLSQP's own feasibility)


def constraint_scale(kw: dict) -> np.ndarray:
    """The size a constraint's tolerances are relative to: its bound, or 1 for a zero bound."""
    bound = np.abs(np.asarray(kw.get("lower", kw.get("upper", 0.0)), float))
    return np.where(bound > 0, bound, 1.0)


def _miss(values: np.ndarray, kw: dict, offset=0.0) -> np.ndarray:
    """By how much ``values`` miss the bounds of constraint keywords ``kw`` moved inward by ``offset`` (0: met)."""
    lo = np.broadcast_to(np.asarray(kw.get("lower", -np.inf), float) + offset, values.shape)
    hi = np.broadcast_to(np.asarray(kw.get("upper", np.inf), float) - offset, values.shape)
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(values), 0.0, np.maximum(lo - values, 0.0) + np.maximum(values - hi, 0.0))


def exact_shortfalls(
    prob, v: Verification, constraints: dict, offsets: dict | None = None, group=None
) -> dict[str, np.ndarray]:
    """Per constraint whose requirement the exact values miss at the current design although the state space meets
    it (its bound moved inward by ``offsets``, to the feasibility tolerance of ``FEASIBLE``): by how much, per entry,
    in the constraint's units (0 elsewhere). A requirement the state space misses too is the optimiser's
    infeasibility, not the approximation's error: no offset can help it."""
    group = design_group(prob, group)
    exact = exact_constraint_values(prob, v, constraints, group)
    out = {}
    for name, e in exact.items():
        kw, off = constraints[name], (offsets or {}).get(name, 0.0)
        ss = _val(prob, group, name).ravel()
        met = _miss(ss, kw, off) <= FEASIBLE * constraint_scale(kw)
        short = np.where(met, _miss(e, kw), 0.0)
        if np.any(short > 0):
            out[name] = short
    return out


def offset_constraints(constraints: dict, offsets: dict[str, np.ndarray]) -> dict:
    """``constraints`` with each bound moved inward by its offset (lower bounds up, upper bounds down)."""
    out = {}
    for name, kw in constraints.items():
        kw = dict(kw)
        d = offsets.get(name)
        if d is not None:
            if "lower" in kw:
                kw["lower"] = np.asarray(kw["lower"], float) + d
            if "upper" in kw:
                kw["upper"] = np.asarray(kw["upper"], float) - d
        out[name] = kw
    return out


def _fit_summary(rfa) -> tuple[int, float | None]:
    k_max = None
    if rfa.provenance:
        ch = json.loads(rfa.provenance).get("chosen") or {}
        k_max = ch.get("k_max")
    return int(rfa.lags.size), k_max


def optimise_verified(
    case,
    make_driver: Callable[[], object],
    start: dict | None = None,
    max_refits: int = 3,
    max_offsets: int = 2,
    recorder: str | os.PathLike | None = None,
    tolerance: dict | None = None,
    check_accepted: bool = True,
    log: Callable[[str], None] | None = None,
    verify: bool = True,
    progress: Callable[[str], None] | None = None,
    rfa=None,
    **problem_kwargs,
) -> VerifiedOptimisation:
    """Optimise ``case`` with drivers from ``make_driver`` until the final design is verified (see the module).

    ``constraints`` (of ``problem_kwargs``) are the requirements: a verified design that misses one on the exact
    values starts a round with that bound moved inward (:func:`exact_shortfalls`), at most ``max_offsets`` times.
    ``start`` sets design inputs before the first round (``{"G": ..., "p_struct": ...}``); ``problem_kwargs``
    go to :func:`problem_from_case` (spec fields, ``objective``, ``constraints``). ``recorder`` names the
    SqliteRecorder of the first round; round r > 0 records to ``<stem>.round<r><suffix>``. ``log`` receives
    one line per event (refits, checks). With ``verify=False`` the driver runs once on the case's fit, nothing is
    checked, and the result says so (``--no-verify`` of ``omase design``). ``progress`` (default: the sink of
    :mod:`omase.om.progress`, if set) receives one line per driver iteration and per verification round.
    """
    tell = progress or sink()

    def say(msg: str) -> None:
        if log is not None:
            log(msg)
        if tell is not None:
            tell(msg)

    def watch(prob, label: str) -> None:
        if tell is not None:
            prob.driver.add_recorder(ProgressRecorder(tell, prob.model, label))

    rfa = load_or_fit(case) if rfa is None else rfa
    if not verify:
        drv = make_driver()
        prob = problem_from_case(
            case,
            driver=drv,
            recorder=None if recorder is None else str(recorder),
            rfa=rfa,
            start=start,
            **problem_kwargs,
        )
        watch(prob, "")
        begin = design_values(prob)
        prob.run_driver()
        msg = getattr(drv, "message", "") or driver_message(drv)
        n_lags, k_max = _fit_summary(rfa)
        rd = Round(0, n_lags, k_max, begin, design_values(prob), msg, False, ["not verified (--no-verify)"])
        v = unverified("not verified (--no-verify): the design rests on the rational approximation alone")
        return VerifiedOptimisation(prob, drv, [rd], v, rfa, False, msg, [drv], driver_optimality(prob, msg))
    values = dict(start or {})
    rounds: list[Round] = []
    drivers = []
    step = None
    requirements = dict(problem_kwargs.pop("constraints", None) or {})
    offsets: dict[str, np.ndarray] = {}
    refits = 0
    for r in range(max_refits + max_offsets + 1):
        problem_kwargs["constraints"] = offset_constraints(requirements, offsets)
        drv = make_driver()
        if step is not None and isinstance(drv, SteepestDescentDriver):
            drv.options["step"] = float(step)  # continue the descent with the step it had reached
        last_ok: dict = {}
        if check_accepted and isinstance(drv, SteepestDescentDriver):

            def check(p, tol=tolerance, keep=last_ok):
                v = verify_design(p, tol)
                if v.ok:
                    keep.clear()
                    keep.update(design_values(p))
                return v.ok, (v.problems[0] if v.problems else "")

            drv.options["check"] = check
        rec = None
        if recorder is not None:
            rp = Path(recorder)
            rec = str(rp if r == 0 else rp.with_name(f"{rp.stem}.round{r}{rp.suffix}"))
        # FM_b (fm_bound) starts at this round's start design, on this round's fit.
        prob = problem_from_case(case, driver=drv, recorder=rec, rfa=rfa, start=values, **problem_kwargs)
        watch(prob, f"round {r}, ")
        begin = design_values(prob)
        prob.run_driver()
        drivers.append(drv)
        msg = getattr(drv, "message", "") or driver_message(drv)
        v = verify_design(prob, tolerance)
        n_lags, k_max = _fit_summary(rfa)
        rd = Round(r, n_lags, k_max, begin, design_values(prob), msg, bool(v.ok), list(v.problems))
        rounds.append(rd)
        say(f"round {r}: {msg}; final design {'verified' if v.ok else 'NOT verified: ' + '; '.join(v.problems[:2])}")
        if v.ok:
            short = exact_shortfalls(prob, v, requirements, offsets)
            if short and sum(1 for x in rounds if x.offset) < max_offsets:
                # Verified (within the check's tolerance), yet a requirement the optimiser met on the state space
                # is missed on the exact values: design again from here to bounds moved inward by the shortfall.
                for name, d in short.items():
                    pad = OFFSET_PAD * constraint_scale(requirements[name])
                    offsets[name] = offsets.get(name, 0.0) + np.where(d > 0, d + pad, 0.0)
                rd.offset = (
                    "requirements missed on the exact values: "
                    + "; ".join(
                        f"{n}[{k}] by {d[k]:.3g}" if d.size > 1 else f"{n} by {d[0]:.3g}"
                        for n, d in short.items()
                        for k in np.flatnonzero(d > 0)
                    )
                    + "; the next round designs to bounds moved inward by the shortfall"
                )
                say(f"round {r}: {rd.offset}")
                values = design_values(prob)
                prob.cleanup()
                continue
            opt = driver_optimality(prob, msg)
            say(f"round {r}: {opt.message}")
            return VerifiedOptimisation(prob, drv, rounds, v, rfa, True, msg, drivers, opt)
        if refits == max_refits:
            break
        refits += 1
        # The new fit serves the design reached (where the optimiser goes on from), not the case's start.
        designs = [design_condition(prob, f"design of round {r}")]
        new, report = auto_fit(case, tolerance=tolerance, extra=designs, own=False)
        rd.refit = (
            f"the fit does not hold at this design ({v.problems[0]}); refitted with {new.lags.size} lags at the "
            f"critical reduced frequencies {', '.join(f'{k:.3g}' for k in report.critical_k)}"
            + ("" if report.met else " (the new fit does not meet the tolerance there either)")
        )
        say(rd.refit)
        if not report.met and last_ok:
            # No fit within max_lags holds at the design the descent reached: keep the last design it accepted
            # that passed the check (with the fit it passed on), and say why the descent ends there.
            prob.cleanup()
            back = problem_from_case(case, rfa=rfa, **problem_kwargs)
            for k, val in last_ok.items():
                back.set_val(k, val)
            back.run_model()
            vb = verify_design(back, tolerance)
            msg = (
                "stopped at the last design that passed the exact check: at the next accepted design no fit "
                f"with up to the maximum number of lags holds ({v.problems[0]})"
            )
            rd.refit += "; kept the last verified design"
            opt = Optimality(False, None, 0.0, "NOT converged: " + msg)
            return VerifiedOptimisation(back, drv, rounds, vb, rfa, bool(vb.ok), msg, drivers, opt)
        if not report.met:
            # No fit within max_lags holds at the design reached (and no verified design to go back to): a round
            # on the new fit would start from a design it cannot verify either, so the run ends here, unverified,
            # and says why (each such round cost a full optimisation: 30 SLSQP iterations in the AFW-like study).
            msg = (
                "stopped: no fit with up to the maximum number of lags holds at the final design "
                f"({v.problems[0]}); it is not verified"
            )
            return VerifiedOptimisation(prob, drv, rounds, v, rfa, False, msg, drivers, driver_optimality(prob, msg))
        rfa = stamp(case, new, fit_settings(case, True))
        values = design_values(prob)
        step = getattr(drv, "last_step", None)
        prob.cleanup()
    message = f"the final design is not verified after {max_refits} refit(s)"
    return VerifiedOptimisation(prob, drv, rounds, v, rfa, False, message, drivers, driver_optimality(prob, msg))


def driver_message(drv) -> str:
    res = getattr(drv, "_scipy_optimize_result", None)
    if res is not None:
        return str(res.message)
    return "done" if drv.result.success else "failed"
