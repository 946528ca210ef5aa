"""ASEDesignGroup and problem_from_case: a case file plus a design spec -> a ready OpenMDAO Problem."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import openmdao.api as om

from ..analysis import model_of
from ..case import Case, load_case
from ..case.structural import design_point
from ..errors import CaseError
from ..statespace import ASEModel, model_inputs
from ..static_aeroelastic import control_effectiveness
from ..structure.modification import ModalBasis
from .control import ControlEffectivenessComp, DependentGainComp, RollMomentComp
from .damping import DampingKSComp, MarginDampingKSComp
from .disk import DiskMarginsComp
from .driver import SteepestDescentDriver
from .flutter import FlutterComp, MatchedFlutterComp
from .margins import MarginsComp
from .objective import FMBoundComp, ObjectiveComp
from .pencil import pencil_names
from .statespace import StateSpaceComp
from .structure import GeneralizedStructureComp, StructuralModificationComp

Q_UNITS = {"SI": "Pa", "in-lb-s": "psi"}
V_UNITS = {"SI": "m/s", "in-lb-s": "inch/s"}
# Constraint scales (the driver sees value/ref): margins by their usual requirement, KS damping by 0.1.
CONSTRAINT_REF = {
    "gm_pos_db": 6.0,
    "gm_neg_db": 6.0,
    "pm_pos_deg": 60.0,
    "pm_neg_deg": 60.0,
    "ks_damping": 0.1,
    "ks_margins": 0.1,
}


@dataclass
class DesignSpec:
    """What is designed.

    ``gains``: (actuator, sensor) pairs that are design variables (bounded by ``gain_bound``);
    ``dependent``: actuator whose gain (with ``sensor``) is solved from the roll requirement
    ``sum_i G_i L_i = L_req`` (None: no dependent gain); ``roll``: how L_i are found, either
    ``{"r": [...], "rigid": [...]}`` (static aeroelastic solution of the current structure, Eq. 40)
    or ``{"fixed": [...]}`` (given L_i like the paper's Table 1); ``L_req`` defaults to the value at
    the case's gains; ``struct``: structural design variables ``{name: {"Ks": [[k, l]], ...}}``
    scaling entries of the generalized matrices (or ``basis``: a ModalBasis from an FE model), with
    ``struct_bounds`` (default: the case's ``lower, upper`` with ``struct="case"``, else 0.5..2);
    ``roll_constraint``: the requirement as an equality constraint instead of a
    dependent gain (for SLSQP); ``ks_rho``: KS aggregation of the gain margins in J;
    ``ks_damping``: add the smooth damping constraint output ``ks_damping`` (options of
    :class:`~omase.om.damping.DampingKSComp`: ``fm_req``, ``rho``, ``n_q``); ``ks_margins``: add the smooth
    margin constraint output ``ks_margins`` over the design's loops (options of
    :class:`~omase.om.damping.MarginDampingKSComp`: ``gm_req``, ``pm_req``, ``rho``, ``n_steps``,
    ``omega_ref``); ``disk``: add the disk margins ``disk_alpha``, ``disk_alpha_multi``, ``disk_alpha_min``
    (options of :class:`~omase.om.disk.DiskMarginsComp`: ``skew``, ``ks_rho``); ``struct_bounds`` may
    hold arrays (one bound per structural variable); ``mass_penalty`` ``w``: add the output
    ``J_mass = J + w (m - m0)/m0`` with ``m`` the basis's structural mass ``mass_struct``;
    ``fm_weight``: the 0.1 of J (0: J = 1/GM_m, when flutter is a constraint); ``fm_bound``: J made of a design
    variable ``FM_b`` with the constraint ``FM_gap = [FM_f - FM_b, FM_div - FM_b] >= 0`` instead of
    ``FM = min(FM_f, FM_div)`` (the same optimum, as J decreases in FM, but smooth where the flutter and the
    zero-frequency crossings meet: SLSQP stalls on that kink of FM); ``law``: filter parameters of
    the case's dynamic law that are design variables (their names, ``law[<loop>].<block>.<param>``, or True for
    all), within ``law_bounds`` times their starting values; ``density``: flutter as the matched point at that
    density (:class:`~omase.om.flutter.MatchedFlutterComp`: ``V_f``, ``q_f = rho V_f^2 / 2``, ``omega_f``, the
    same ``FM``), the margins and the roll moment still at the case's V and q_d (a consistent flight condition has
    ``q_d = rho V^2 / 2``).
    """

    gains: list[tuple[int, int]] = field(default_factory=list)
    gain_bound: float = 0.16
    dependent: int | None = None
    sensor: int = 0
    roll: dict | None = None
    L_req: float | None = None
    struct: dict = field(default_factory=dict)
    basis: ModalBasis | None = None
    struct_bounds: tuple | None = None
    roll_constraint: bool = False
    ks_rho: float | None = None
    q_design: float | None = None
    q_max: float | None = None
    n_q: int = 61
    objective: bool = True
    loops: list[tuple[int, int]] | None = None
    ks_damping: dict | None = None
    ks_margins: dict | None = None
    disk: dict | None = None
    mass_penalty: float | None = None
    fm_weight: float = 0.1
    fm_bound: bool = False
    law: list[str] | bool | None = None
    law_bounds: tuple = (0.5, 2.0)
    density: float | None = None


def _g_units(model: ASEModel) -> str | None:
    kinds = {s.kind for s in model.sensors}
    return {frozenset({"rate"}): "s", frozenset({"acceleration"}): "s**2"}.get(frozenset(kinds))


class ASEDesignGroup(om.Group):
    """Structure -> state space -> flutter, margins, roll moment -> objective (ARCHITECTURE.md).

    Promoted inputs: ``G``, ``actuator_a``, ``actuator_omega``, ``actuator_zeta``, ``p_struct``
    (with structural variables), ``q_design``, ``Bs``, ``sensor_c``; outputs ``q_f``, ``omega_f``,
    ``FM``, ``gm_pos_db``, ``gm_neg_db``, ``pm_pos_deg``, ``pm_neg_deg`` (one entry per loop),
    ``roll_moment``, ``J``, and with the spec's ``ks_damping`` / ``ks_margins`` those smooth constraints.
    """

    def initialize(self):
        self.options.declare(
            "case",
            default=None,
            allow_none=True,
            recordable=False,
            desc="the case (a Case or its path): the model, q_max, q_design, units and the exact check's tolerance",
        )
        self.options.declare(
            "model",
            types=ASEModel,
            default=None,
            allow_none=True,
            recordable=False,
            desc="the ASE model (default: the case's, with its stored fit)",
        )
        self.options.declare(
            "spec",
            types=DesignSpec,
            default=None,
            allow_none=True,
            recordable=False,
            desc="what is designed (default: DesignSpec(), the analysis)",
        )
        self.options.declare(
            "q_max",
            types=float,
            default=None,
            allow_none=True,
            desc="top of the q range searched, units of q_units (default: the case's)",
        )
        self.options.declare(
            "q_design",
            types=float,
            default=None,
            allow_none=True,
            desc="design dynamic pressure, units of q_units (default: the case's; without a case "
            "the input must be set)",
        )
        self.options.declare(
            "q_units", default=None, allow_none=True, desc="units of q (default: the case's, Pa or psi)"
        )

    def _resolve(self):
        """The model, q_max, q_design and q units from the options, filled from the case where not given (a
        group without a case needs ``model`` and ``q_max``)."""
        o = self.options
        case = o["case"]
        if case is not None and not isinstance(case, Case):
            case = load_case(case)
            o["case"] = case
        if o["model"] is None:
            if case is None:
                raise ValueError(f"{self.msginfo}: give the option 'case' (or 'model' and 'q_max')")
            o["model"] = model_of(case)
        if o["q_max"] is None:
            if case is None or case.q_max is None:
                raise ValueError(f"{self.msginfo}: option 'q_max' is not set (and the case has no analysis.q_max)")
            o["q_max"] = float(case.q_max)
        if case is not None:
            if o["q_design"] is None and case.q_design is not None:
                o["q_design"] = float(case.q_design)
            if o["q_units"] is None:
                o["q_units"] = Q_UNITS[case.units]
        if o["spec"] is None:
            o["spec"] = DesignSpec()

    def setup(self):
        self._resolve()
        m, spec = self.options["model"], self.options["spec"]
        case = self.options["case"]
        qu = self.options["q_units"]
        gu = _g_units(m)
        na, ns = m.G.shape
        basis = spec.basis
        if basis is None and spec.struct:
            basis = ModalBasis.scaling_generalized(m.Ms, m.Ks, m.Mc, spec.struct)
        if basis is not None:
            self.add_subsystem("structure", StructuralModificationComp(basis=basis), promotes=["*"])
        else:
            self.add_subsystem(
                "structure",
                GeneralizedStructureComp(n=m.n, nc=m.Mc.shape[1], values={"Ms": m.Ms, "Ks": m.Ks, "Mc": m.Mc}),
                promotes=["*"],
            )
        self.add_subsystem("statespace", StateSpaceComp(model=m), promotes=["*"])
        has_roll = spec.roll is not None
        if has_roll:
            surf = list(m.surface_of)
            fixed = spec.roll.get("fixed")
            self.add_subsystem(
                "effectiveness",
                ControlEffectivenessComp(
                    A0=m.rfa.A0,
                    r=np.asarray(spec.roll.get("r", np.zeros(m.n)), float),
                    rigid=list(spec.roll.get("rigid", [])),
                    surface_of=surf,
                    fixed=None if fixed is None else np.asarray(fixed, float),
                    q_units=qu,
                ),
                promotes=["*"],
            )
        dep = spec.dependent if (has_roll and not spec.roll_constraint) else None
        self.add_subsystem(
            "gains",
            DependentGainComp(
                shape=(na, ns), dependent=dep, sensor=spec.sensor, L_req=float(spec.L_req or 0.0), g_units=gu
            ),
            promotes=["*"],
        )
        closed = [("G", "G_closed")]
        pencil = pencil_names(m)  # the pencil arrays at their pattern (PencilInterface)
        reads = [*pencil, "q_design", *closed]  # what every stability component reads
        loops = spec.loops if spec.loops is not None else [tuple(map(int, ij)) for ij in zip(*np.nonzero(m.G))]
        self.loops = loops
        # A flutter-only group of a case without a design dynamic pressure has no FM (nothing to make one of); any
        # output that needs q_d makes it an input that must be set.
        uses = [loops, has_roll, spec.ks_damping is not None, spec.ks_margins is not None, spec.disk is not None]
        self.with_q_design = self.options["q_design"] is not None or any(bool(u) for u in uses)
        if spec.density is None:
            flutter_comp = FlutterComp(
                model=m, q_max=self.options["q_max"], n_q=spec.n_q, q_units=qu, g_units=gu, with_fm=self.with_q_design
            )
        else:
            flutter_comp = MatchedFlutterComp(
                model=m,
                density=float(spec.density),
                q_max=self.options["q_max"],
                n_v=spec.n_q,
                q_units=qu,
                v_units=None if case is None else V_UNITS[case.units],
                g_units=gu,
                with_fm=self.with_q_design,
            )
        self.add_subsystem(
            "flutter",
            flutter_comp,
            promotes_inputs=reads if self.with_q_design else [*pencil, *closed],
            promotes_outputs=["*"],
        )
        if spec.fm_bound and not (loops and spec.objective):
            raise ValueError(f"{self.msginfo}: fm_bound bounds the FM of J, J needs the objective and a closed loop")
        if loops:
            self.add_subsystem(
                "margins",
                MarginsComp(model=m, loops=[list(ij) for ij in loops], q_units=qu, g_units=gu),
                promotes_inputs=reads,
                promotes_outputs=["*"],
            )
            if spec.objective:
                self.add_subsystem(
                    "objective",
                    ObjectiveComp(n_loops=len(loops), ks_rho=spec.ks_rho, fm_weight=spec.fm_weight),
                    promotes=["*"] if not spec.fm_bound else ["J", "gm_pos_db", ("FM", "FM_b")],
                )
                if spec.fm_bound:
                    self.add_subsystem("fm_bound", FMBoundComp(), promotes=["*"])
                    self.set_input_defaults("FM_b", val=0.0)
                if spec.mass_penalty is not None:
                    if basis is None or not np.any(basis.dmass) or basis.mass0 <= 0:
                        raise ValueError("mass_penalty needs structural variables whose basis carries mass0 and dmass")
                    w, m0 = float(spec.mass_penalty), float(basis.mass0)
                    self.add_subsystem(
                        "penalty",
                        om.ExecComp(
                            "J_mass = J + w * (mass_struct - m0) / m0",
                            w={"val": w, "constant": True},
                            m0={"val": m0, "constant": True},
                            has_diag_partials=True,
                        ),
                        promotes=["*"],
                    )
        if spec.ks_damping is not None:
            self.add_subsystem(
                "damping",
                DampingKSComp(model=m, q_units=qu, g_units=gu, **spec.ks_damping),
                promotes_inputs=reads,
                promotes_outputs=["*"],
            )
        if spec.ks_margins is not None and loops:
            self.add_subsystem(
                "margin_damping",
                MarginDampingKSComp(
                    model=m, loops=[list(ij) for ij in loops], q_units=qu, g_units=gu, **spec.ks_margins
                ),
                promotes_inputs=reads,
                promotes_outputs=["*"],
            )
        if spec.disk is not None and loops:
            self.add_subsystem(
                "disk",
                DiskMarginsComp(
                    model=m, actuators=sorted({int(i) for i, _ in loops}), q_units=qu, g_units=gu, **spec.disk
                ),
                promotes_inputs=reads,
                promotes_outputs=["*"],
            )
        if has_roll:
            self.add_subsystem(
                "roll",
                RollMomentComp(shape=(na, ns), sensor=spec.sensor, g_units=gu),
                promotes_inputs=closed + ["L_delta"],
                promotes_outputs=["*"],
            )
        self.set_input_defaults("G", val=m.G, units=gu)
        q_d = self.options["q_design"]
        if self.with_q_design:  # no plausible default: NaN until set (every stability component refuses it by name)
            self.set_input_defaults("q_design", val=np.nan if q_d is None else q_d, units=qu)


def _find(items: list[str], name, what: str, file: str) -> int:
    if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
        if not 0 <= int(name) < len(items):  # indices are checked like names (an IndexError deep inside otherwise)
            raise CaseError(
                file, what, f"{what} index {int(name)} out of range 0..{len(items) - 1} ({', '.join(items)})"
            )
        return int(name)
    if name not in items:
        raise CaseError(file, what, f"unknown {what} {name!r} (known: {', '.join(items)})")
    return items.index(name)


def prepare_condition(path: str | os.PathLike | Case, rfa=None, spec: dict | None = None):
    """``(case, model, spec, q_d, q_max)`` of one design problem: the case read, its model (with ``rfa``, else its
    stored fit), the :class:`DesignSpec` resolved against it (the case's structural variables and bounds, gains and
    the dependent actuator by index, the roll requirement) (:func:`problem_from_case`, and one condition of
    :func:`omase.om.multipoint.problem_from_cases`)."""
    spec = dict(spec or {})
    case = path if isinstance(path, Case) else load_case(path)
    model = model_of(case) if rfa is None else ASEModel.from_case(case, rfa)
    s = DesignSpec(**spec)
    file = case.file
    case_design = s.struct == "case"
    if case_design:  # the case's own structural design variables (structure.design)
        if case.design is None:
            raise CaseError(file, "structure.design", "missing: the case declares no structural design variables")
        d = case.design
        s.basis = ModalBasis.from_design(d)
        s.struct = {}
        if s.struct_bounds is None and "lower" in d and "upper" in d:
            s.struct_bounds = (d["lower"], d["upper"])
    if s.struct_bounds is None:
        s.struct_bounds = (0.5, 2.0)
    acts = [a.surface for a in model.actuators]
    sens = [x.name for x in model.sensors]
    s.gains = [(_find(acts, i, "actuator", file), _find(sens, j, "sensor", file)) for i, j in s.gains]
    if s.dependent is not None:
        s.dependent = _find(acts, s.dependent, "actuator", file)
    q_d = s.q_design if s.q_design is not None else case.q_design
    q_max = s.q_max if s.q_max is not None else case.q_max
    if q_max is None:
        raise CaseError(file, "analysis.q_max", "missing (give it in the case or as q_max=)")
    if s.fm_bound and q_d is None:
        raise CaseError(file, "analysis.q_design", "missing: fm_bound bounds the flutter margin, which needs q_d")
    if s.roll is not None:
        _roll_law_check(model, s, file)
    if s.roll is not None and s.L_req is None:
        s.L_req = _roll_at(model, s, q_d)
    return case, model, s, q_d, q_max


def set_condition_start(
    prob: om.Problem,
    prefix: str,
    case: Case,
    model: ASEModel,
    s: DesignSpec,
    q_d,
    case_design: bool = False,
    shared: bool = False,
) -> None:
    """The start values of one design group's inputs (``prefix``: its path and a dot, or ``""``); with
    ``case_design`` the case's own structural design point; ``shared``: G and p_struct come from a connection
    (several conditions' shared design variables) and are not set here."""
    for k, v in model_inputs(model).items():
        prob.set_val(prefix + k, v)
    if not (s.struct or s.basis is not None):
        prob.set_val(prefix + "Ms_gen", model.Ms)
        prob.set_val(prefix + "Ks_gen", model.Ks)
        prob.set_val(prefix + "Mc_gen", model.Mc)
    if case_design and not shared:
        prob.set_val(prefix + "p_struct", design_point(case.design))  # the case's own design point
    if not shared:
        prob.set_val(prefix + "G", model.G)
    if q_d is not None:
        prob.set_val(prefix + "q_design", q_d)


def add_gain_and_structure_design_vars(prob: om.Problem, G_shape: tuple[int, int], s: DesignSpec) -> None:
    """The spec's designed gains (``G`` entries; the dependent one left out unless the roll requirement is a
    constraint) and structural variables (``p_struct`` within ``struct_bounds``) as the driver's design variables."""
    if s.gains:
        flat = [
            i * G_shape[1] + j for i, j in s.gains if not (s.dependent == i and s.sensor == j and not s.roll_constraint)
        ]
        # Scaled to their bounds: gains (~0.03), gauges (~1) and filter frequencies (~100) share one step.
        prob.model.add_design_var("G", indices=flat, lower=-s.gain_bound, upper=s.gain_bound, ref=s.gain_bound)
    if s.struct or s.basis is not None:
        lo, hi = (np.asarray(b, float) for b in s.struct_bounds)
        prob.model.add_design_var("p_struct", lower=lo, upper=hi, ref=float(np.max(np.abs(hi))))


def add_recorder(prob: om.Problem, recorder: str | os.PathLike) -> None:
    """A SqliteRecorder of every driver iteration (every variable, the design variables, objective and
    constraints)."""
    # An absolute path: OpenMDAO would put a relative one in the problem's output folder.
    rec = om.SqliteRecorder(str(Path(recorder).resolve()))
    prob.driver.add_recorder(rec)
    opts = prob.driver.recording_options
    opts["includes"] = ["*"]
    opts["record_desvars"] = opts["record_objectives"] = opts["record_constraints"] = True


def problem_from_case(
    path: str | os.PathLike | Case,
    driver=None,
    recorder: str | None = None,
    reports=None,
    objective: str = "J",
    constraints: dict | None = None,
    rfa=None,
    objective_options: dict | None = None,
    start: dict | None = None,
    **spec,
) -> om.Problem:
    """An ``om.Problem`` for a case, set up and ready; with no spec, the analysis of the case as it is.

    ``spec`` holds the fields of :class:`DesignSpec`; gains and the dependent actuator may be given
    by index or by name (``("flap", "pitch_rate")``). ``driver`` is attached with design variables
    (gains within ``+-gain_bound``, ``p_struct`` within ``struct_bounds``), objective ``J`` and, with
    ``roll_constraint``, ``roll_moment == L_req``. ``recorder`` names a SqliteRecorder file that
    records every driver iteration. ``reports`` is passed to ``om.Problem`` (None: no reports;
    True: OpenMDAO's reports plus the omase root-locus and margins report of each run).
    ``objective`` names the output minimised (``J``, ``J_mass``, ...; ``objective_options`` go to
    ``add_objective``, e.g. ``{"scaler": -1.0}`` to maximise ``q_div``); ``constraints`` maps outputs
    to ``add_constraint`` keywords (``{"FM": {"lower": 0.44}, "gm_pos_db": {"lower": 6.0}}``).
    ``rfa`` replaces the case's stored fit (a refit of :func:`omase.om.verified.optimise_verified`).
    ``start`` sets design inputs after the case's own (``{"G": ..., "p_struct": ..., "law": ...}``), before
    ``FM_b`` (``fm_bound``) is started at the margin of that design.
    The problem keeps the case and the spec (``prob.omase_case``, ``prob.omase_spec``) for the exact check.
    """
    case, model, s, q_d, q_max = prepare_condition(path, rfa, spec)
    file = case.file
    qu = Q_UNITS[case.units]
    prob = om.Problem(reports=reports)
    group = ASEDesignGroup(
        case=case, model=model, spec=s, q_max=float(q_max), q_design=None if q_d is None else float(q_d), q_units=qu
    )
    prob.model.add_subsystem("ase", group, promotes=["*"])
    if driver is not None:
        prob.driver = driver
        add_gain_and_structure_design_vars(prob, model.G.shape, s)
        if s.law:
            idx, lo, hi = _law_design(model, s, file)
            prob.model.add_design_var("law", indices=idx, lower=lo, upper=hi, ref=np.maximum(np.abs(hi), 1e-300))
        prob.model.add_objective(objective, **(objective_options or {}))
        if s.roll_constraint and s.roll is not None:
            prob.model.add_constraint("roll_moment", equals=s.L_req, ref=abs(s.L_req) or 1.0)
        if s.fm_bound:
            # FM >= -2 everywhere (-1 - sigma with |sigma| <= 1 for a loop unstable from the start); FM_f and
            # FM_div saturate at q_max/q_d - 1.
            prob.model.add_design_var("FM_b", lower=-2.0, upper=float(q_max / q_d) - 1.0, ref=1.0)
            prob.model.add_constraint("FM_gap", lower=0.0, ref=1.0)
        for name, kw in (constraints or {}).items():
            prob.model.add_constraint(name, **({"ref": CONSTRAINT_REF[name]} if name in CONSTRAINT_REF else {}) | kw)
        if recorder is not None:
            add_recorder(prob, recorder)
    if isinstance(driver, SteepestDescentDriver) and driver.options["final_check"] is None:
        driver.options["final_check"] = stability_at_design
    prob.setup(force_alloc_complex=True)
    set_condition_start(prob, "", case, model, s, q_d, case_design=spec.get("struct") == "case")
    prob.model_path = Path(case.path) if case.path is not None else None
    prob.omase_case, prob.omase_spec, prob.omase_q_max = case, s, float(q_max)
    for k, v in (start or {}).items():
        prob.set_val(k, v)
    if s.fm_bound and driver is not None:
        start_fm_bound(prob)
    return prob


def start_fm_bound(prob: om.Problem) -> None:
    """``FM_b`` (``DesignSpec.fm_bound``) at the margin of the current design, ``min(FM_f, FM_div)``: a feasible
    start whose J is the paper's (one evaluation, which the driver's first reuses; a design set after it needs
    this again: give it to ``problem_from_case`` as ``start``)."""
    prob.run_model()
    prob.set_val("FM_b", prob.get_val("FM"))


UNIT_STEADY_BLOCKS = ("notch", "lowpass2", "lowpass1", "leadlag")  # F(0) = 1 whatever their parameters


def _roll_law_check(model: ASEModel, s: DesignSpec, file: str) -> None:
    """The roll requirement sum_i G_i L_i = L_req (Eq. 40) is steady: it holds for a dynamic law only where the
    filters of the roll sensor's loops have unit steady gain for every value of their parameters."""
    law = model.law
    if law is None:
        return
    if law.matrices is not None:
        raise CaseError(
            file,
            "control.law",
            "the roll requirement (roll=) needs the steady gain of each loop to be its G; a law given as matrices "
            "has K(0) = Dc - Cc Ac^-1 Bc: give the law as filter chains or leave roll= out",
        )
    acts, sens = [a.surface for a in model.actuators], [x.name for x in model.sensors]
    for lp in law.loops:
        bad = [b.kind for b in lp.blocks if b.kind not in UNIT_STEADY_BLOCKS]
        if lp.sensor == s.sensor and bad:
            raise CaseError(
                file,
                "control.law",
                f"the roll requirement (roll=) is steady, but loop {law.loop_name(lp, acts, sens)} has a {bad[0]} "
                f"block whose steady gain is not 1 (only {', '.join(UNIT_STEADY_BLOCKS)} keep K(0) = G)",
            )


def _law_design(model: ASEModel, s: DesignSpec, file: str):
    """Indices and bounds of the filter parameters that are design variables."""
    if model.law is None or not model.law.loops:
        raise CaseError(file, "control.law", "missing: the spec designs filter parameters, the case has no law")
    acts, sens = [a.surface for a in model.actuators], [x.name for x in model.sensors]
    names = [n for n, _, _ in model.law.parameters(acts, sens)]
    want = names if s.law is True else list(s.law)
    for n in want:
        if n not in names:
            raise CaseError(file, "control.law", f"unknown filter parameter {n!r} (known: {', '.join(names)})")
    idx = [names.index(n) for n in want]
    v = model.law.vector(acts, sens).astype(float)[idx]
    a, b = s.law_bounds[0] * v, s.law_bounds[1] * v  # factors of the starting value (either sign)
    return idx, np.minimum(a, b), np.maximum(a, b)


def stability_at_design(prob: om.Problem) -> tuple[bool, str]:
    """Whether the problem's current design is stable at q_d, from its outputs: ``FM > 0`` (no flutter below q_d,
    no loop unstable from the start) and every loop's ``GM+ > 0`` (a loop unstable at q_d has a negative, restoring
    GM+ or the -40 dB saturation). Returns ``(ok, message in the engineer's terms)``."""
    fm = float(prob.get_val("FM")[0])
    bad = [] if fm > 0 else [f"FM = {fm:.4g} (flutter at or below q_d)"]
    try:
        gm = np.atleast_1d(prob.get_val("gm_pos_db"))
    except KeyError:  # no loop closed: flutter only
        gm = np.zeros(0)
    if gm.size:
        if np.any(gm <= 0):
            bad.append(f"GM+ = {', '.join(f'{g:.3g}' for g in gm)} dB (a loop unstable at q_d)")
    if bad:
        return False, "the final design is unstable at q_d: " + "; ".join(bad)
    return True, ""


def _roll_at(model: ASEModel, s: DesignSpec, q_d: float | None) -> float:
    """The roll moment of the case's own gains (the default requirement keeps the start feasible)."""
    fixed = s.roll.get("fixed")
    if fixed is not None:
        L = np.asarray(fixed, float)
    else:
        e = control_effectiveness(
            model.Ks, model.rfa.A0, float(q_d), np.asarray(s.roll["r"], float), list(s.roll.get("rigid", []))
        )
        L = e.elastic[list(model.surface_of)]
    return float(model.G[:, s.sensor] @ L)
