"""The questions a user asks of a case, answered from the core: flutter, margins, sensitivities, clearance.

Each function returns the result objects behind the CLI contract (docs/conventions.md), so scripts, the CLI,
the sweeps and the OpenMDAO layer share one path. Every state-space answer comes with its exact check
(:mod:`omase.verification`) unless the caller asks for none, and then it says so.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .case import Case
from .errors import CaseError
from .fits import is_auto, load_or_fit
from .stability.disk import disk_analysis, disk_margin_derivatives
from .stability.flutter import FlutterResult, flutter, matched_flutter
from .stability.margins import MarginsResult, margin_derivatives, margins
from .stability.sensitivity import flutter_omega_derivatives, flutter_q_derivatives, from_pencil, named
from .statespace import ASEModel, eigen_derivatives
from .verification import Verification, start_roots, tolerance_of, unverified, verify

REQUIREMENTS = {"FM": 0.44, "GM": 6.0, "PM": 60.0}  # paper / docs/benchmarks.md section 6: FM, |GM| [dB], |PM| [deg]
MARGIN_KEYS = (("gm_pos", "gm_pos_db"), ("gm_neg", "gm_neg_db"), ("pm_pos", "pm_pos_deg"), ("pm_neg", "pm_neg_deg"))
Q_UNITS = {"SI": "Pa", "in-lb-s": "psi"}
NOT_VERIFIED = "not verified (--no-verify): the answer rests on the rational approximation alone"


def model_of(case: Case, warn: Callable[[str], None] | None = None) -> ASEModel:
    """The case's ASE model with its stored RFA (or a new in-memory fit, reported to ``warn``)."""
    return ASEModel.from_case(case, load_or_fit(case, warn))


def require(case: Case, value: float | None, field: str, flag: str) -> float:
    """A positive analysis setting from the command line (``flag``) or the case, else a CaseError naming it."""
    if value is not None:
        if not (value > 0 and np.isfinite(value)):
            raise CaseError(flag, "", f"must be positive and finite, got {value}")
        if not 1e-30 <= value <= 1e30:
            raise CaseError(flag, "", f"{value:g} is outside the magnitudes omase works with (1e-30 .. 1e30)")
        return float(value)
    value = getattr(case, field)
    if value is None:
        raise CaseError(case.file, f"analysis.{field}", f"missing (give it in the case or with {flag})")
    return float(value)


def flutter_of(
    model: ASEModel, q_max: float, density: float | None = None, progress: Callable[[int, int], None] | None = None
) -> FlutterResult:
    """Flutter at the case's V, or the matched point at ``density``."""
    if density is not None:
        return matched_flutter(model, density, q_max, progress=progress)
    return flutter(model, q_max, progress=progress)


def checked(
    case: Case | None,
    model: ASEModel,
    flutter_result: FlutterResult | None = None,
    margins_result: MarginsResult | None = None,
    do_verify: bool = True,
) -> Verification:
    """The exact check of the answers (or a verification that says it was not requested)."""
    tol = tolerance_of(case)
    if not do_verify:
        return unverified(NOT_VERIFIED, tol)
    unit = Q_UNITS.get(case.units, "") if case is not None else ""
    return verify(model, flutter_result, margins_result, tol, q_unit=unit)


def advice(case: Case | None, model: ASEModel | None = None, **question) -> str:
    """What to do about a failed check, in the user's terms. ``question`` holds the command's conditions
    (``density``, ``q_max``, ``q_design``, ``G``): when the stored automatic fit was verified at other conditions,
    the advice says to put this one into the case before refitting."""
    if case is None or case.path is None:
        return "refit the approximation (omase.fits.fit_case with the automatic fit)"
    cmd = f"omase fit {case.path}"
    if not is_auto(case):
        return f"let omase choose the fit (aerodynamics.rfa.auto: true) and run `{cmd}`"
    prov = json.loads(model.rfa.provenance) if (model is not None and model.rfa.provenance) else {}
    conds = prov.get("conditions") or []
    other = []
    dens = question.get("density")
    if dens is not None and not any(c.get("density") == dens for c in conds):
        other.append(f"analysis.density: {dens:g}")
    for key in ("q_max", "q_design"):
        val = question.get(key)
        if val is not None and not any(c.get(key) == val for c in conds):
            other.append(f"analysis.{key}: {val:g}")
    G = question.get("G")
    if G is not None and conds and not any(np.array_equal(np.asarray(c.get("G")), np.asarray(G)) for c in conds):
        other.append("control.gains (the gains analysed)")
    if other:
        return (
            "the stored fit was verified at the case's own conditions, not this one: set "
            + ", ".join(other)
            + f" in the case and run `{cmd}`"
        )
    return f"run `{cmd}` (the automatic fit is verified at the case's conditions)"


def unstable_at_start_json(res: FlutterResult) -> list[dict]:
    """Roots unstable already at the smallest q analysed (upper half-plane), for the JSON contract, with
    their reduced frequency there (beyond the tabulated range the fit extrapolates)."""
    return [
        {"re": float(lam.real), "im": float(lam.imag), "rigid_body": bool(rigid), "k": float(k)}
        for lam, rigid, k in start_roots(res, np.inf)
    ]


def sensitivities(model: ASEModel, q_max: float, q_design: float | None) -> dict:
    """Analytic derivatives of q_f, omega_f and every margin (docs/conventions.md ``sensitivities``).

    One eigen-triplet per critical point (the flutter point, and each margin's critical root)
    gives the derivatives with respect to every variable at once.
    """
    return sensitivity_results(model, q_max, q_design)[0]


def sensitivity_results(
    model: ASEModel, q_max: float, q_design: float | None
) -> tuple[dict, FlutterResult, MarginsResult | None]:
    """:func:`sensitivities` with the flutter and margins results it came from (for their verification)."""
    fr = flutter(model, q_max)
    out: dict = {"q_f": fr.q_f, "omega_f": fr.omega_f, "d": {}}
    if fr.critical is not None and fr.q_f:
        c = fr.critical
        d = eigen_derivatives(fr.pencil, fr.q_f, fr.G, c.lam, c.x, c.y)
        out["d"]["q_f"] = named(flutter_q_derivatives(d), model)
        out["d"]["omega_f"] = named(flutter_omega_derivatives(d), model)
    mr = None
    if q_design is not None and model.G.size:
        mr = margins(model, q_design, pencil=fr.pencil)
        out["q_design"] = q_design
        for lp in mr.loops:
            for key, name in MARGIN_KEYS:
                dm = margin_derivatives(mr, lp, key)
                if dm is not None:
                    out["d"][f"{name}[{lp.i},{lp.j}]"] = named(dm, model)
        if mr.stable:
            out["d"] |= disk_sensitivities(model, q_design, fr.pencil)
    return out, fr, mr


def disk_sensitivities(model: ASEModel, q_design: float, pencil=None) -> dict[str, dict[str, float]]:
    """Derivatives of the disk sizes (``disk_alpha[i,j]``: the loop at actuator i, j its sensor, the first when it
    has several; ``disk_alpha``: all loops at once) with respect to every design variable, from one linear solve
    per peak chained through the pencil arrays (docs/conventions.md)."""
    dres = disk_analysis(model, q_design, pencil=pencil)
    out = {}
    for d in dres.loops:
        dp = disk_margin_derivatives(dres.system, d)
        out[f"disk_alpha[{d.loop},{dres.sensors[d.loop][0]}]"] = named(from_pencil(dp, model), model)
    if dres.multi is not None:
        out["disk_alpha"] = named(from_pencil(disk_margin_derivatives(dres.system, dres.multi), model), model)
    return out


@dataclass
class Clearance:
    """A clearance verdict at q_d: the instability margin, the loops' margins against the requirements, and
    the exact check. ``cleared`` only when every requirement is shown met by a verified answer, judged on the
    exact values (``judged_on``: 'exact', or 'state space' when there is no exact solution, which never clears);
    ``reasons`` says why not, one line each. ``q_inst``/``kind``: the lowest instability of any kind (Eq. 10)
    in the state space, ``q_inst_exact``/``kind_exact`` in the exact solution."""

    q_design: float | None
    q_max: float
    flutter: FlutterResult
    margins: MarginsResult | None
    verification: Verification
    requirements: dict
    fm: float | None = None
    fm_lower_bound: bool = False
    reasons: list[str] = field(default_factory=list)
    cleared: bool = False
    has_verdict: bool = False
    q_inst: float | None = None
    kind: str | None = None
    q_inst_exact: float | None = None
    kind_exact: str | None = None
    judged_on: str = "state space"

    def lowest_instability(self) -> dict:
        """The ``lowest_instability`` object of designs.json and the JSON contract."""
        return {"q": self.q_inst, "q_exact": self.q_inst_exact, "kind": self.kind, "kind_exact": self.kind_exact}


def exact_margin_values(v: Verification) -> dict[tuple[str, str], dict[str, float | None]]:
    """Per loop ``(actuator, sensor)``: the exact value of each margin (``gm_pos_db`` ...), from the check."""
    return {(x["actuator"], x["sensor"]): {n: x.get(f"{n}_exact") for _, n in MARGIN_KEYS} for x in v.loops}


def clearance(
    case: Case,
    model: ASEModel,
    q_max: float,
    q_design: float | None,
    do_verify: bool = True,
    requirements: dict | None = None,
    G: np.ndarray | None = None,
    n_q: int = 121,
    progress: Callable[[int, int], None] | None = None,
) -> Clearance:
    """The lowest instability of any kind to q_max (flutter or divergence, Eq. 10), the flutter margin
    ``FM = q_inst/q_d - 1`` and the margins at q_d against the requirements (default: the paper's FM >= 0.44,
    |GM| >= 6 dB, |PM| >= 60 deg), judged on the exact solution of the tabulated Q(ik) (docs/conventions.md,
    "Instabilities and clearance").

    Never cleared: a model with roots unstable at the smallest q analysed; a q range too short to show the
    flutter-margin requirement (``q_max < (1 + FM_req) q_d`` with no instability found); an instability of any
    kind below ``(1 + FM_req) q_d``; a nominal loop unstable at q_d; a margin short of its requirement; an
    answer the exact solution contradicts (or none to check it against).
    """
    Gc = model.G if G is None else np.asarray(G, float)
    fr = flutter(model, q_max, G=Gc, n_q=n_q, progress=progress)
    mr = margins(model, q_design, G=Gc) if (q_design is not None and Gc.size and Gc.any()) else None
    v = checked(case, model, fr, mr, do_verify)
    return judge(fr, mr, v, q_design, q_max, Q_UNITS.get(case.units, ""), requirements)


def judge(
    fr: FlutterResult,
    mr: MarginsResult | None,
    v: Verification,
    q_design: float | None,
    q_max: float,
    unit: str = "",
    requirements: dict | None = None,
) -> Clearance:
    """The clearance rule of :func:`clearance` (and of every study's final design) on answers already computed:
    the state-space flutter and margins results and their exact check ``v``. Judged on the exact values where the
    check has them (docs/conventions.md, "Instabilities and clearance")."""
    req = dict(REQUIREMENTS if requirements is None else requirements)
    c = Clearance(q_design, q_max, fr, mr, v, req, q_inst=fr.q_inst, kind=fr.kind)
    if v.checked and v.exact is not None:
        c.q_inst_exact, c.kind_exact, c.judged_on = v.exact.q_inst, v.exact.kind, "exact"
    elif v.checked and v.q_f_exact is not None:  # the large-model path: the critical flutter point only
        c.q_inst_exact, c.kind_exact, c.judged_on = v.q_f_exact, "flutter", "exact"
    if q_design is None:
        return c
    c.has_verdict = True
    need = (1.0 + req["FM"]) * q_design
    if fr.unstable_roots_at_start:
        lam = fr.unstable_roots_at_start[0][0]
        c.reasons.append(
            f"{len(fr.unstable_roots_at_start)} root(s) unstable already at the smallest q analysed "
            f"(e.g. {lam.real:.4g}{lam.imag:+.4g}i 1/s): the model is never cleared"
        )
    exact = c.judged_on == "exact"
    q_j, kind_j = (c.q_inst_exact, c.kind_exact) if exact else (c.q_inst, c.kind)
    src = "exact" if exact else "state space"
    if q_j is not None:
        c.fm = (q_j - q_design) / q_design
        if c.fm < req["FM"]:
            c.reasons.append(
                f"{kind_j} at q = {q_j:.6g} {unit} ({src}) < (1 + {req['FM']}) q_d = {need:g} {unit}: "
                f"FM = {c.fm:.3f} < {req['FM']}"
            )
    else:
        c.fm, c.fm_lower_bound = (q_max - q_design) / q_design, True
        if q_max < need:
            c.reasons.append(
                f"no instability below q_max = {q_max:g} {unit}, but q_max < (1 + {req['FM']}) q_d = {need:g} "
                f"{unit}: the range cannot show the flutter-margin requirement (raise --q-max)"
            )
    if mr is not None:
        if not mr.stable:
            c.reasons.append(f"the nominal closed loop is unstable at q_d = {q_design:g} {unit}: no margins")
        ex_m = exact_margin_values(v) if exact else {}
        for lp in mr.loops:
            ex_lp = ex_m.get((lp.actuator, lp.sensor))
            for key, name in MARGIN_KEYS:
                val = getattr(lp, key).value if ex_lp is None else ex_lp[name]
                lim = req["GM"] if key.startswith("gm") else req["PM"]
                if val is not None and abs(val) < lim:
                    u = "dB" if key.startswith("gm") else "deg"
                    c.reasons.append(
                        f"{name.split('_')[0].upper()}{'+' if 'pos' in key else '-'} of {lp.actuator} <- {lp.sensor} "
                        f"= {val:.2f} {u} ({src if ex_lp is not None else 'state space'}; required "
                        f"|{name[:2].upper()}| >= {lim:g} {u})"
                    )
    if not v.ok:
        c.reasons.append(
            "the state-space answer is not verified against the exact solution"
            + (f" ({v.reason})" if v.reason else f" ({len(v.problems)} disagreement(s), see the warnings)")
        )
    c.cleared = not c.reasons
    return c


def design_record(
    study: str,
    design: str,
    model,
    flutter_result,
    margins_result,
    v: Verification,
    q_max: float | None = None,
    unit: str = "",
    requirements: dict | None = None,
    q_design: float | None = None,
    **extra,
) -> dict:
    """One final design as ``designs.json`` lists it (docs/conventions.md, "Design records"): the gains, the
    state-space and the exact q_f, omega_f, divergence and lowest instability, every margin beside its exact
    value, whether the exact check passed, and whether the design is ``cleared`` by the rule of ``omase analyse``
    (:func:`judge`) with the reasons when not."""
    loops = []
    by = {(x["actuator"], x["sensor"]): x for x in v.loops}
    if margins_result is not None:
        for lp in margins_result.loops:
            item = {"actuator": lp.actuator, "sensor": lp.sensor, "gain": lp.gain}
            ex = by.get((lp.actuator, lp.sensor), {})
            for key, name in MARGIN_KEYS:
                m = getattr(lp, key)
                item[name] = m.value
                item[f"{key}_omega"] = m.omega
                item[f"{name}_exact"] = ex.get(f"{name}_exact")
            loops.append(item)
    fr = flutter_result
    q_d = q_design if q_design is not None else (None if margins_result is None else margins_result.q_design)
    cl = judge(fr, margins_result, v, q_d, fr.q_max if q_max is None else q_max, unit, requirements)
    out = {
        "study": study,
        "design": design,
        "G": np.asarray(model.G, float).tolist(),
        "q_design": q_d,
        "q_f": fr.q_f,
        "omega_f": fr.omega_f,
        "q_f_exact": v.q_f_exact,
        "omega_f_exact": v.omega_f_exact,
        "divergence_q": fr.divergence_q,
        "divergence_q_exact": v.divergence_q_exact,
        "lowest_instability": cl.lowest_instability(),
        "margins": loops,
        "verified": bool(v.ok),
        "cleared": bool(cl.cleared) if cl.has_verdict else False,
        "problems": list(v.problems),
        "reasons": list(cl.reasons) if cl.has_verdict else ["no design dynamic pressure: no verdict"],
    }
    out.update(extra)
    return out
