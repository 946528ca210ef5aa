"""Rational approximations that meet a stated accuracy: the automatic minimum-state fit (``omase fit``).

The state-space answers are only as good as the fit of Q(ik), and a fit that is good "on average" can
miss the flutter mode altogether (a 6-lag fit of the BAH tables to k = 2 flutters on the 9.9 Hz hump
mode at +35 % in V). So the fit is driven by the questions the case asks, checked by their exact
answers (:mod:`omase.verification`):

1. the exact frequency-domain solution of every analysis condition of the case (flutter at the
   case's V up to q_max, the matched point at its density, the margins at q_d; with the case's
   gains and, for a closed-loop case, the open loop too) gives the critical reduced frequencies
   (flutter, margin crossovers);
2. minimum-state fits (Karpel's method, Eq. 2) exact at k = 0, exact in slope at k = 0 for the
   columns of rigid-body modes (their aerodynamic damping: roll, plunge, pitch), with weighted
   points at the critical reduced frequencies (so a small but decisive term is not swamped by the
   large high-k terms), over fit ranges from a few times the highest critical k to the table's end,
   with 2, 3, ... lags;
3. the first fit (fewest aerodynamic states) whose state-space answers all agree with the exact
   ones within the tolerance is kept; when none does up to ``max_lags``, the best one is kept and
   the fit says that the tolerance was not met.

The stored fit records the tolerance, the conditions it was verified at and the result.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import CaseError
from .rfa import RFA, default_lags, fit_minimum_state, fit_roger, normalised_weights, term_errors
from .stability.flutter import flutter, matched_flutter
from .stability.frequency_domain import ExactSolveError, FDSystem, exact_flutter, exact_margins, exact_matched
from .stability.margins import margins
from .statespace import ASEModel, case_gaf
from .verification import exact_memo, start_roots, tolerance_of, verify

MAX_LAGS = 10  # default cap on the number of lags the automatic fit tries
CRITICAL_WEIGHT = 100.0  # weight of the points at the critical reduced frequencies, relative to the table's
RANGE_FACTORS = (3.0, 6.0, 12.0)  # fit ranges tried: these multiples of the highest critical k, and the table's end
TARGET = (
    0.5  # a fit is accepted when its answers agree within this fraction of the tolerance (margin for nearby designs)
)


@dataclass
class Condition:
    """One analysis condition the fit must serve: gains G (and, for a design, its structure ``Ms, Ks, Mc``
    in the case's modal basis), flutter (fixed V, or matched at a density) and/or margins at q_design of
    ``loops`` (default: every nonzero gain)."""

    label: str
    G: np.ndarray
    q_max: float
    density: float | None = None
    q_design: float | None = None
    Ms: np.ndarray | None = None
    Ks: np.ndarray | None = None
    Mc: np.ndarray | None = None
    loops: list[tuple[int, int]] | None = None
    law: object = None  # a design's filter parameters (omase.control_law.ControlLaw); None: the case's law
    Bs: np.ndarray | None = None  # a design's structural damping (modal damping that follows the structure)

    def structure(self) -> dict:
        pairs = (("Ms", self.Ms), ("Ks", self.Ks), ("Mc", self.Mc), ("Bs", self.Bs))
        return {k: v for k, v in pairs if v is not None}

    def to_json(self) -> dict:
        out = {"label": self.label, "G": np.asarray(self.G).tolist(), "q_max": self.q_max}
        out |= {"density": self.density, "q_design": self.q_design, "modified_structure": bool(self.structure())}
        return out


@dataclass
class AutoFitReport:
    """What the automatic fit tried and what it kept (stored with the fit as its provenance)."""

    tolerance: dict
    conditions: list[dict]
    critical_k: list[float]
    tried: list[dict] = field(default_factory=list)
    chosen: dict | None = None
    met: bool = False
    problems: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {
            "auto": True,
            "tolerance": self.tolerance,
            "conditions": self.conditions,
            "critical_k": self.critical_k,
            "tried": self.tried,
            "chosen": self.chosen,
            "met": self.met,
            "problems": self.problems,
        }


def conditions_of(case) -> list[Condition]:
    """The case's analysis conditions: its gains (and the open loop, for a closed-loop case)."""
    if case.q_max is None:
        raise CaseError(case.file, "analysis.q_max", "missing: the automatic fit needs the analysed q range")
    gains = [("case gains", np.array(case.G, float))]
    if case.G.size and np.any(case.G):
        gains.append(("open loop", np.zeros_like(case.G, dtype=float)))
    out = []
    densities = [d for d in [case.density, *getattr(case, "densities", [])] if d is not None]
    for label, G in gains:
        out.append(Condition(label, G, case.q_max, None, case.q_design if label == "case gains" else None))
        for d in dict.fromkeys(densities):
            out.append(Condition(f"{label}, matched at density {d:g}", G, case.q_max, d, None))
    return out


def critical_reduced_frequencies(case, conditions: list[Condition]) -> list[float]:
    """Reduced frequencies of the exact critical roots: flutter (fixed V and matched) and margin crossovers."""
    sysx = FDSystem.from_case(case)
    ks: list[float] = []
    for c in conditions:
        s = replace(sysx, G=np.asarray(c.G, float), **{k: np.asarray(v, float) for k, v in c.structure().items()})
        if c.law is not None:
            s = replace(s, law=c.law)
        if c.density is not None:
            ex = exact_matched(s, c.density, c.q_max)
            if ex.q_f is not None:
                ks.append(ex.omega_f * case.b / ex.V_f)
            continue
        ex = exact_flutter(s, c.q_max)
        if ex.q_f is not None:
            ks.append(ex.omega_f * case.b / case.V)
        if c.q_design is not None and case.actuators:
            net = sum(1 if x.direction == "unstable" else -1 for x in ex.crossings if x.q < c.q_design)
            if net > 0:
                continue
            loops = c.loops if c.loops is not None else list(zip(*np.nonzero(c.G)))
            for i, j in loops:
                if c.G[i, j] == 0:
                    continue
                try:
                    ms = exact_margins(s, c.q_design, int(i), int(j)).values()
                except ExactSolveError:  # no critical point from this loop; the verification reports it
                    continue
                for m in ms:
                    if m is not None and m[1] > 0:
                        ks.append(m[1] * case.b / case.V)
    ks = sorted({round(float(k), 12) for k in ks if 0 < k <= case.k[-1]})
    return ks


def _fit(case, n_lags: int, k_top: float, critical_k: list[float], method: str) -> RFA:
    """One candidate: the table up to ``k_top`` plus weighted points at the critical k, exact at k = 0, slopes
    of the rigid-body columns exact at k = 0."""
    Q = np.concatenate([case.Qs, case.Qc], axis=2)
    use = case.k <= k_top * (1 + 1e-12)
    k, Qf = case.k[use], Q[use]
    W = normalised_weights(Qf)
    if critical_k:
        gaf = case_gaf(case)
        kc = np.array(critical_k, float)
        k = np.r_[k, kc]
        Qf = np.concatenate([Qf, np.array([gaf(x) for x in kc])])
        W = np.concatenate([W, CRITICAL_WEIGHT * np.broadcast_to(W[:1], (kc.size, *W.shape[1:]))])
    rigid = np.r_[np.max(np.abs(case.Ks), axis=0) == 0.0, np.zeros(case.nc, bool)]
    # The slope dQ/ds_bar = Im dQ/dk at k = 0 of the spline, as the exact solution takes it at p = 0: then a real
    # root crossing the origin (a rate loop through a rigid-body rate) is where the exact one is.
    slope = np.imag(case_gaf(case).dk(0.0)) if rigid.any() else None
    cols = rigid if rigid.any() else None
    lags = default_lags(n_lags, min(1.0, k_top))
    if method == "roger":
        rfa = fit_roger(k, Qf, case.n, lags, W, slope=slope, slope_columns=cols)
    else:
        rfa = fit_minimum_state(k, Qf, case.n, lags, W, slope=slope, slope_columns=cols)
    rfa.error = term_errors(Q[use], rfa.evaluate(case.k[use]))
    return rfa


def _check(case, rfa: RFA, conditions: list[Condition], tol: dict) -> tuple[bool, float, list[str]]:
    """Verify one fit at every condition: (ok, worst normalised error, problems)."""
    model = ASEModel.from_case(case, rfa)
    problems: list[str] = []
    worst = 0.0
    for c in conditions:
        m = model.with_(G=c.G, **c.structure())
        try:
            fr = matched_flutter(m, c.density, c.q_max, G=c.G) if c.density else flutter(m, c.q_max, G=c.G)
            loops = [tuple(x) for x in c.loops] if c.loops is not None else None
            mr = margins(m, c.q_design, G=c.G, loops=loops) if (c.q_design is not None and c.G.any()) else None
            v = verify(m, fr, mr, tol)
        except Exception as exc:  # a fit whose model cannot be analysed is simply not chosen
            return False, np.inf, [f"{c.label}: {type(exc).__name__}: {exc}"]
        problems += [f"{c.label}: {p}" for p in v.problems]
        # An elastic root unstable at the smallest q beyond the tables is the fit's extrapolation (aerodynamic damping
        # of the wrong sign at high k): the exact solution cannot refute it, so the fit must not produce it.
        for lam, rigid, k in start_roots(fr, float(case.k[-1])):
            if not rigid and k > case.k[-1]:
                problems.append(f"{c.label}: root {lam:.4g} unstable at the smallest q, k = {k:.3g} beyond the tables")
        errs = [abs(x) / tol[k] for x, k in ((v.q_f_error, "q_f"), (v.omega_f_error, "omega_f")) if x is not None]
        worst = max([worst, *errs]) + 10.0 * len(v.problems)
    return not problems, worst, problems


def auto_fit(
    case,
    tolerance: dict | None = None,
    max_lags: int | None = None,
    progress: Callable | None = None,
    extra: list[Condition] | None = None,
    own: bool = True,
):
    """The automatic fit of a case: ``(rfa, report)``; ``rfa.provenance`` holds the report as JSON.

    ``extra`` adds conditions to the case's own (a design's gains and structure, when a design loop refits
    the approximation at the design it reached: :func:`omase.om.verified.optimise_verified`); with
    ``own=False`` the fit serves the ``extra`` conditions only.
    """
    spec = case.rfa or {}
    tol = tolerance_of(case, tolerance)
    max_lags = int(spec.get("max_lags", MAX_LAGS) if max_lags is None else max_lags)
    method = spec.get("method", "minimum-state")
    conditions = (conditions_of(case) if own else []) + list(extra or [])
    if not conditions:
        raise ValueError("auto_fit needs at least one condition")
    kc = critical_reduced_frequencies(case, conditions)
    report = AutoFitReport(tol, [c.to_json() for c in conditions], kc)
    ranges = fit_ranges(case, conditions, kc)
    target = {k: TARGET * v for k, v in tol.items()}
    usable = [k_top for k_top in ranges if int(np.sum(case.k <= k_top * (1 + 1e-12))) >= 4]
    # Conditions whose every root sits at a tiny k (a reference velocity of 1e6 m/s) leave no range with four
    # tabulated points: fit the whole table, and let the check say how good that is.
    with exact_memo():  # every candidate is checked against the same exact solutions: computed once
        return _search(case, usable, max_lags, kc, method, conditions, target, report, progress)


def _search(case, usable, max_lags, kc, method, conditions, target, report, progress):
    """The candidates of :func:`auto_fit` in order, the first that passes the check, else the best."""
    best = None
    for k_top in usable or [float(case.k[-1])]:
        for n_lags in range(2, max_lags + 1):
            rfa = _fit(case, n_lags, k_top, kc, method)
            ok, worst, problems = _check(case, rfa, conditions, target)
            entry = {"n_lags": n_lags, "k_max": float(k_top), "ok": ok, "problems": len(problems)}
            report.tried.append(entry)
            if progress is not None:
                progress(n_lags, k_top, ok)
            if best is None or worst < best[0]:
                best = (worst, rfa, entry, problems)
            if ok:
                report.chosen, report.met = entry, True
                return _finish(rfa, report, entry), report
    _, rfa, entry, problems = best
    report.chosen, report.met, report.problems = entry, False, problems
    return _finish(rfa, report, entry), report


def model_frequency_top(case) -> float:
    """The highest frequency the case's roots start from [rad/s]: in-vacuo modes and actuators, with 20 % margin."""
    w2 = np.abs(np.linalg.eigvals(np.linalg.solve(case.Ms, case.Ks)))
    tops = [np.sqrt(w2.max())] + [a.omega for a in case.actuators] + [a.a for a in case.actuators]
    return 1.2 * float(max(tops))


def fit_ranges(case, conditions: list[Condition], critical_k: list[float]) -> list[float]:
    """Fit ranges to try, the first covering the model's frequencies at the analysed airspeeds (the case's V;
    for a matched point, the exact flutter speed or the top of the range), then narrower ones around
    the critical reduced frequencies."""
    k_end = float(case.k[-1])
    w_top = model_frequency_top(case)
    ks = []
    for c in conditions:
        V = case.V
        if c.density is not None:
            V = float(np.sqrt(2 * c.q_max / c.density))
        ks.append(w_top * case.b / V)
    first = min(k_end, max(ks))
    out = [first]
    if critical_k:
        for f in RANGE_FACTORS[::-1]:
            k = min(k_end, f * max(critical_k))
            if k < first * (1 - 1e-9) and all(abs(k / x - 1) > 0.05 for x in out):
                out.append(k)
    return out


def _finish(rfa: RFA, report: AutoFitReport, entry: dict) -> RFA:
    rfa.provenance = json.dumps(report.to_json() | {"chosen": entry})
    return rfa
