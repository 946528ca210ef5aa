"""Design over several flight conditions: one :class:`~omase.om.group.ASEDesignGroup` per condition in an
``om.ParallelGroup`` (one condition per rank under MPI), the design variables shared, each condition with its own
constraints, the objective the worst condition's.

A condition (:class:`FlightCondition`) is a case file (its Mach number's tables and fit), its design dynamic
pressure and, for matched-point flutter, a density. The shared design variables are the gains (and the case's
structural variables with ``struct="case"``): every condition's ``G`` and ``p_struct`` are connected to one
``IndepVarComp`` (promoted ``G``, ``p_struct``). The objective is ``J_worst``, a KS upper bound of the conditions'
J (the design must hold everywhere, and the worst condition is the one a clearance report would name; KS keeps the
objective smooth where the worst condition changes) or, with ``aggregate="sum"``, their sum.
:func:`optimise_verified_conditions` is the optimise - verify - refit loop for every condition.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import openmdao.api as om

from ..autofit import auto_fit
from ..case import Case, load_case
from ..case.structural import design_point
from ..fits import fit_settings, load_or_fit, stamp
from ..objective import smallest
from ..verification import Verification
from .group import (
    CONSTRAINT_REF,
    Q_UNITS,
    ASEDesignGroup,
    add_gain_and_structure_design_vars,
    add_recorder,
    prepare_condition,
    set_condition_start,
)
from .optimality import driver_optimality
from .verified import (
    OFFSET_PAD,
    constraint_scale,
    design_condition,
    design_record,
    design_values,
    driver_message,
    exact_shortfalls,
    offset_constraints,
    verify_design,
)


@dataclass
class FlightCondition:
    """One flight condition: a case (file or :class:`~omase.case.Case`), its design dynamic pressure (default the
    case's), matched-point flutter at ``density`` (default: at the case's V over q), the top of the q range, and a
    mass case ``dMs`` (fuel, stores: an offset of the generalized mass in the case's modal basis; the structure
    and the aerodynamics are the case's)."""

    case: str | os.PathLike | Case
    name: str | None = None
    q_design: float | None = None
    density: float | None = None
    q_max: float | None = None
    mach: float | None = None  # the case's Mach number, for records and reports
    dMs: np.ndarray | None = None  # a mass case: added to the case's generalized mass at this condition (n x n)


class WorstCaseComp(om.ExplicitComponent):
    """``J_worst``: a KS upper bound of the conditions' objectives ``J_0 .. J_n-1`` (``-KS_min(-J)``, within
    ``ln(n)/rho`` of the largest), or their sum."""

    def initialize(self):
        self.options.declare("n", types=int, desc="number of conditions")
        self.options.declare("ks_rho", types=float, default=50.0, desc="KS sharpness [1/J] (default 50)")
        self.options.declare("aggregate", values=("ks", "sum"), default="ks", desc="ks (worst case) or sum")

    def setup(self):
        n = self.options["n"]
        for i in range(n):
            self.add_input(f"J_{i}", val=0.0, desc=f"objective of condition {i}")
        self.add_output("J_worst", val=0.0, desc="worst condition's objective (KS) or the sum")
        self.declare_partials("J_worst", [f"J_{i}" for i in range(n)])

    def _aggregate(self, inputs):
        J = np.array([inputs[f"J_{i}"][0] for i in range(self.options["n"])])
        if self.options["aggregate"] == "sum":
            return float(np.sum(J)), np.ones_like(J)
        v, d = smallest(-J, self.options["ks_rho"])
        return -float(np.real(v)), np.real(np.asarray(d))

    def compute(self, inputs, outputs):
        outputs["J_worst"] = self._aggregate(inputs)[0]

    def compute_partials(self, inputs, partials):
        d = self._aggregate(inputs)[1]
        for i in range(self.options["n"]):
            partials["J_worst", f"J_{i}"] = d[i]


def _name(c: FlightCondition, i: int, case: Case) -> str:
    """A condition's group name: its own, else its case file's stem, as an OpenMDAO name."""
    base = c.name or (case.path.stem if case.path is not None else f"condition{i}")
    return re.sub(r"\W", "_", base)


def problem_from_cases(
    conditions: list[FlightCondition],
    driver=None,
    recorder: str | None = None,
    objective: str = "J",
    aggregate: str = "ks",
    worst_rho: float = 50.0,
    constraints: dict | None = None,
    rfas: list | None = None,
    offsets: dict | None = None,
    **spec,
) -> om.Problem:
    """An ``om.Problem`` over several flight conditions, set up and ready (the multi-condition
    :func:`~omase.om.group.problem_from_case`).

    Every condition is an :class:`ASEDesignGroup` of its own case under ``conditions.<name>`` (``spec``: the
    :class:`~omase.om.group.DesignSpec` fields every condition shares; a condition's ``q_design``, ``density`` and
    ``q_max`` are its own). The cases must have the same actuators and sensors (the gains are shared) and, with
    ``struct="case"``, the same structural variables. ``constraints`` (``{"FM": {"lower": 0.44}, ...}``) hold at
    every condition; ``roll_constraint`` asks each condition's roll moment to be at least the requirement
    (``roll_moment / L_req >= 1``, ``L_req`` the spec's or each case's own: one set of gains cannot meet several
    requirements exactly). The objective is ``J_worst`` of the conditions' ``objective`` (:class:`WorstCaseComp`,
    sharpness ``worst_rho``). ``rfas``: one fit per condition in place of the stored ones (a refit of
    :func:`optimise_verified_conditions`); ``offsets``: ``{condition name: {constraint: shift}}``, a condition's
    bounds moved inward (:func:`omase.om.verified.offset_constraints`)."""
    if not conditions:
        raise ValueError("problem_from_cases needs at least one flight condition")
    if spec.get("fm_bound"):
        # J_worst aggregates each condition's J; one bound per condition would be a design variable per condition.
        raise ValueError("fm_bound is an option of one flight condition (problem_from_case), not of problem_from_cases")
    prepared = []
    for i, c in enumerate(conditions):
        own = dict(spec) | {k: v for k, v in (("q_design", c.q_design), ("density", c.density), ("q_max", c.q_max))}
        rfa = None if rfas is None else rfas[i]
        case, model, s, q_d, q_max = prepare_condition(c.case, rfa, own)
        prepared.append((c, case, model, s, q_d, q_max))
    first = prepared[0]
    s0 = first[3]
    has_struct = s0.basis is not None or bool(s0.struct)
    for c, case, model, *_rest in prepared:  # refused before anything is set up
        if c.dMs is None:
            continue
        if has_struct:
            raise ValueError(f"{case.file}: a mass case (dMs) with structural design variables is not supported")
        dMs = np.asarray(c.dMs, float)
        if dMs.shape != model.Ms.shape or not np.allclose(dMs, dMs.T):
            raise ValueError(f"{case.file}: dMs must be a symmetric {model.n} x {model.n} matrix")
    layout = ([a.surface for a in first[2].actuators], [x.name for x in first[2].sensors])
    for _c, case, model, s, _, _ in prepared[1:]:
        mine = ([a.surface for a in model.actuators], [x.name for x in model.sensors])
        if mine != layout:
            raise ValueError(f"{case.file}: actuators and sensors {mine} differ from the first condition's {layout}")
        if (s.basis is None) != (first[3].basis is None) or (
            s.basis is not None and list(s.basis.names) != list(first[3].basis.names)
        ):
            raise ValueError(f"{case.file}: structural design variables differ from the first condition's")
    names = []
    for i, (c, case, *_rest) in enumerate(prepared):
        n = _name(c, i, case)
        names.append(n if n not in names else f"{n}_{i}")
    prob = om.Problem(reports=None)
    shared = prob.model.add_subsystem("design", om.IndepVarComp(), promotes=["*"])
    G0 = first[2].G
    shared.add_output("G", val=G0)
    if has_struct:
        p0 = np.ones(len(s0.basis.names)) if s0.basis is not None else np.ones(len(s0.struct))
        shared.add_output("p_struct", val=p0)
    par = prob.model.add_subsystem("conditions", om.ParallelGroup())
    for name, (_c, case, model, s, q_d, q_max) in zip(names, prepared):
        par.add_subsystem(
            name,
            ASEDesignGroup(
                case=case,
                model=model,
                spec=s,
                q_max=float(q_max),
                q_design=None if q_d is None else float(q_d),
                q_units=Q_UNITS[case.units],
            ),
        )
        prob.model.connect("G", f"conditions.{name}.G")
        if has_struct:
            prob.model.connect("p_struct", f"conditions.{name}.p_struct")
    prob.model.add_subsystem(
        "worst", WorstCaseComp(n=len(names), ks_rho=float(worst_rho), aggregate=aggregate), promotes_outputs=["J_worst"]
    )
    for i, name in enumerate(names):
        prob.model.connect(f"conditions.{name}.{objective}", f"worst.J_{i}")
    if driver is not None:
        prob.driver = driver
        add_gain_and_structure_design_vars(prob, G0.shape, s0)
        prob.model.add_objective("J_worst")
        for i, (name, (_, _, _, s, _, _)) in enumerate(zip(names, prepared)):
            color = i // 2  # two conditions of one colour sit on two ranks: their reverse solves run at once
            if s.roll_constraint and s.roll is not None:
                prob.model.add_constraint(
                    f"conditions.{name}.roll_moment",
                    **({"upper": s.L_req} if s.L_req < 0 else {"lower": s.L_req}),
                    ref=abs(s.L_req) or 1.0,
                    parallel_deriv_color=f"roll_{color}",
                )
            own = offset_constraints(constraints or {}, (offsets or {}).get(name, {}))
            for cname, kw in own.items():
                ref = {"ref": CONSTRAINT_REF[cname]} if cname in CONSTRAINT_REF else {}
                prob.model.add_constraint(
                    f"conditions.{name}.{cname}", **(ref | kw), parallel_deriv_color=f"{cname}_{color}"
                )
        if recorder is not None:
            add_recorder(prob, recorder)
    prob.setup(force_alloc_complex=True)
    for name, (c, case, model, s, q_d, _) in zip(names, prepared):
        set_condition_start(prob, f"conditions.{name}.", case, model, s, q_d, shared=True)
        if c.dMs is not None:
            prob.set_val(f"conditions.{name}.Ms_gen", model.Ms + np.asarray(c.dMs, float))
    prob.set_val("G", G0)
    if has_struct and spec.get("struct") == "case":
        prob.set_val("p_struct", design_point(first[1].design))
    prob.omase_conditions = [(name, c, case, s) for name, (c, case, *_r) in zip(names, prepared)]
    return prob


def condition_groups(prob) -> list[str]:
    """The pathnames of a :func:`problem_from_cases` problem's condition groups, in order."""
    return [f"conditions.{name}" for name, *_ in prob.omase_conditions]


def verify_conditions(prob, tolerance: dict | None = None) -> dict[str, Verification]:
    """The exact check of every condition at the problem's current design (:func:`verify_design` per group)."""
    return {name: verify_design(prob, tolerance, group=f"conditions.{name}") for name, *_ in prob.omase_conditions}


def conditions_record(prob, study: str, design: str, checks: dict | None = None, optimality=None, **extra) -> dict:
    """The problem's current design as one ``designs.json`` entry with a ``conditions`` list: per condition its case
    file, Mach number, q_f and the exact q_f, verified and cleared (by the rule of ``omase analyse``) and its whole
    record; the design is verified and cleared when every condition is."""
    checks = verify_conditions(prob) if checks is None else checks
    rows = []
    for name, c, case, _s in prob.omase_conditions:
        rec = design_record(prob, study, f"{design} at {name}", checks[name], group=f"conditions.{name}")
        row = {
            "name": name,
            "case": case.path.name if case.path is not None else case.name,
            "mach": c.mach,
            "q_f": rec["q_f"],
            "q_f_exact": rec["q_f_exact"],
            "verified": rec["verified"],
            "cleared": rec["cleared"],
        }
        try:  # the condition's objective J (Eq. 42), where the group has one
            row["J"] = float(np.asarray(prob.get_val(f"conditions.{name}.J")).ravel()[0])
        except KeyError:
            pass
        if _s.roll is not None:
            row["roll_moment"] = float(np.asarray(prob.get_val(f"conditions.{name}.roll_moment")).ravel()[0])
            row["L_req"] = float(_s.L_req)
        rows.append(row | {"record": rec})
    out = {
        "study": study,
        "design": design,
        "G": np.asarray(prob.get_val("G"), float).tolist(),
        "J_worst": float(np.asarray(prob.get_val("J_worst")).ravel()[0]),
        "conditions": rows,
        "verified": all(r["verified"] for r in rows),
        "cleared": all(r["cleared"] for r in rows),
    }
    if optimality is not None:
        out["optimality"] = optimality.to_json() if hasattr(optimality, "to_json") else dict(optimality)
    return out | extra


@dataclass
class ConditionsResult:
    """The outcome of :func:`optimise_verified_conditions`: the problem at its final design, every condition's
    check, the fits used, the rounds' messages, and whether every condition is verified."""

    problem: om.Problem
    verifications: dict[str, Verification]
    rfas: list
    rounds: list[str]
    verified: bool
    message: str
    optimality: object


def optimise_verified_conditions(
    conditions: list[FlightCondition],
    make_driver: Callable[[], object],
    max_refits: int = 2,
    tolerance: dict | None = None,
    log: Callable[[str], None] | None = None,
    start: dict | None = None,
    max_offsets: int = 2,
    **problem_kwargs,
) -> ConditionsResult:
    """Optimise over every condition until every condition's final design is verified: after a round, each
    condition whose check fails is refitted at the design reached (its critical reduced frequencies weighted,
    :func:`omase.autofit.auto_fit`) and the next round starts from that design, at most ``max_refits`` times. A
    design verified everywhere that misses a requirement on the exact values of a condition (met on the state space)
    is designed again with that condition's bound moved inward by the shortfall (:func:`exact_shortfalls`), at most
    ``max_offsets`` times, as :func:`omase.om.optimise_verified` does for one condition.
    ``start``: design inputs of the first round (``{"G": ...}``); ``problem_kwargs`` go to
    :func:`problem_from_cases`."""
    say = log or (lambda _m: None)
    cases = [c.case if isinstance(c.case, Case) else load_case(c.case) for c in conditions]
    conditions = [replace(c, case=case) for c, case in zip(conditions, cases)]
    rfas = [load_or_fit(case) for case in cases]
    values: dict = dict(start or {})
    rounds: list[str] = []
    requirements = dict(problem_kwargs.pop("constraints", None) or {})
    offsets: dict[str, dict] = {}
    n_offsets = refits = 0
    for r in range(max_refits + max_offsets + 1):
        drv = make_driver()
        prob = problem_from_cases(
            conditions, driver=drv, rfas=rfas, constraints=requirements, offsets=offsets, **problem_kwargs
        )
        for k, v in values.items():
            prob.set_val(k, v)
        prob.run_driver()
        msg = getattr(drv, "message", "") or driver_message(drv)
        checks = verify_conditions(prob, tolerance)
        failed = [n for n, v in checks.items() if not v.ok]
        line = f"round {r}: {msg}; " + (
            "every condition verified" if not failed else "NOT verified at " + ", ".join(failed)
        )
        rounds.append(line)
        say(line)
        if not failed:
            short = {
                n: exact_shortfalls(prob, checks[n], requirements, offsets.get(n), group=f"conditions.{n}")
                for n in checks
            }
            short = {n: d for n, d in short.items() if d}
            if short and n_offsets < max_offsets:
                n_offsets += 1
                for n, d in short.items():
                    own = offsets.setdefault(n, {})
                    for cname, miss in d.items():
                        pad = OFFSET_PAD * constraint_scale(requirements[cname])
                        own[cname] = own.get(cname, 0.0) + np.where(miss > 0, miss + pad, 0.0)
                line = f"round {r}: requirements missed on the exact values: " + "; ".join(
                    f"{n} {c} by {np.max(m):.3g}" for n, d in short.items() for c, m in d.items()
                )
                rounds.append(line + "; the next round designs to bounds moved inward by the shortfall")
                say(rounds[-1])
                values = design_values(prob)
                continue
            opt = driver_optimality(prob, msg)
            return ConditionsResult(prob, checks, rfas, rounds, True, msg, opt)
        if refits == max_refits:
            break
        refits += 1
        for i, (name, *_rest) in enumerate(prob.omase_conditions):
            if name in failed:
                extra = [design_condition(prob, f"design of round {r}", group=f"conditions.{name}")]
                new, report = auto_fit(cases[i], tolerance=tolerance, extra=extra, own=False)
                rfas[i] = stamp(cases[i], new, fit_settings(cases[i], True))
                say(f"round {r}: {name} refitted with {new.lags.size} lags ({'met' if report.met else 'NOT met'})")
        values = design_values(prob)
    msg = f"not every condition is verified after {max_refits} refit(s)"
    return ConditionsResult(prob, checks, rfas, rounds, False, msg, driver_optimality(prob, msg))
