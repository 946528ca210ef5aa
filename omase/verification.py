"""Every state-space answer checked against the exact frequency-domain solution (CONVENTIONS "Verification").

The state space rests on a rational approximation of Q(ik); an optimiser or a clearance exploits any
error in it. :func:`verify` solves the same question on the tabulated Q(ik) itself
(:mod:`omase.stability.frequency_domain`): the flutter crossings at fixed V or at a matched density,
divergence, and the gain and phase margins at q_d, and compares:

- ``q_f``, ``omega_f`` (and ``V_f``) and the divergence dynamic pressure within the tolerance;
- every state-space crossing against the exact ones (``spurious``: a state-space crossing the exact
  solution does not have) and every exact destabilising crossing below the state-space q_f that the
  state space did not find (``missed``); two crossings are the same crossing when q and omega agree
  within 10 % and the direction is the same;
- each margin of each loop within ``gm_db`` / ``pm_deg``; a margin that exists in one solution only fails;
- roots unstable at the smallest q analysed that appear in the state space only (a fit artefact).

Large models (``full=False``) check the critical points only: the exact root nearest the state-space
flutter point and margin crossovers, a few exact eigen-solutions instead of a sweep.
"""

from __future__ import annotations

import copy
import hashlib
import pickle
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np

from .stability.disk import disk_geometry
from .stability.eigen import NOISE, at_origin, eig_lr
from .stability.frequency_domain import (
    ExactFlutter,
    ExactSolveError,
    FDSystem,
    exact_disk_margins,
    exact_flutter,
    exact_margins,
    exact_matched,
    k_floor,
    refine_exact,
)
from .stability.margins import RANGE_END

METHOD = "frequency-domain, tabulated Q(ik), cubic spline in k"
TOLERANCE = {"q_f": 0.01, "omega_f": 0.01, "gm_db": 0.5, "pm_deg": 2.0}  # docs/conventions.md defaults
SAME = 0.1  # crossings agreeing within 10 % in q and omega (and in direction) are the same crossing
FULL_LIMIT = 400  # states; above, only the critical points are checked (the large-model path)
MARGIN_KEYS = (("gm_pos", "gm_pos_db", "gm_db"), ("gm_neg", "gm_neg_db", "gm_db"))
MARGIN_KEYS += (("pm_pos", "pm_pos_deg", "pm_deg"), ("pm_neg", "pm_neg_deg", "pm_deg"))
# RANGE_END (omase.stability.margins): where both solutions stop looking for a margin. A margin one of them finds
# within tolerance of it while the other's crossing lies just beyond it ("none") is the same answer, not a
# disagreement (an optimiser that maximises a margin stops exactly there: GM+ 40.000 dB exact, none in the state
# space, in the two-condition typical-section design).


@dataclass
class Verification:
    """Outcome of the exact check; ``to_json`` is the ``verification`` object of the CLI contract.

    ``problems`` are one-line messages in the engineer's terms (quantity, both values, the tolerance);
    ``reason`` says why nothing could be checked.
    """

    ok: bool
    tolerance: dict
    q_f_exact: float | None = None
    omega_f_exact: float | None = None
    V_f_exact: float | None = None
    q_f_error: float | None = None
    omega_f_error: float | None = None
    divergence_q_exact: float | None = None
    missed: list[dict] = field(default_factory=list)
    spurious: list[dict] = field(default_factory=list)
    beyond_tables: list[dict] = field(default_factory=list)  # roots the checked frequency range does not reach
    loops: list[dict] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    reason: str | None = None
    scope: str = "full"
    omega_max: float | None = None
    exact: ExactFlutter | None = None
    checked: bool = True
    n_start: int = 0  # roots unstable at the smallest q analysed (state space; the start check confirms them)

    @property
    def only_beyond_tables(self) -> bool:
        """The one problem is roots beyond the tables: no refit can help (the tables must reach them)."""
        return bool(self.beyond_tables) and len(self.problems) == 1

    def to_json(self) -> dict:
        out = {
            "method": METHOD,
            "ok": bool(self.ok),
            "tolerance": dict(self.tolerance),
            "q_f_exact": self.q_f_exact,
            "omega_f_exact": self.omega_f_exact,
            "V_f_exact": self.V_f_exact,
            "q_f_error": self.q_f_error,
            "omega_f_error": self.omega_f_error,
            "missed": list(self.missed),
            "loops": list(self.loops),
            "divergence_q_exact": self.divergence_q_exact,
            "spurious": list(self.spurious),
            "beyond_tables": list(self.beyond_tables),
            "scope": self.scope,
            "omega_max": self.omega_max,
            "problems": list(self.problems),
            "notes": list(self.notes),
        }
        if self.reason is not None:
            out["reason"] = self.reason
        return out


def tolerance_of(case=None, override: dict | None = None) -> dict:
    """Tolerances: docs/conventions.md defaults, the case's ``analysis.tolerance``, then ``override``."""
    tol = dict(TOLERANCE)
    if case is not None and getattr(case, "tolerance", None):
        tol.update(case.tolerance)
    if override:
        tol.update(override)
    return tol


_MEMO: list[dict] = []  # the active exact-solution memos (innermost last)


@contextmanager
def exact_memo() -> Iterator[None]:
    """Inside it, an exact solution asked for again (the same system, gains, structure and range) is computed once:
    the exact answer does not depend on the rational approximation, so the automatic fit's candidate fits at one
    design share it (each candidate used to redo the same omega sweeps)."""
    _MEMO.append({})
    try:
        yield
    finally:
        _MEMO.pop()


def _memo(fn, sysx: FDSystem, *args, **kwargs):
    """``fn(sysx, *args, **kwargs)``, through the innermost :func:`exact_memo` when one is active (a copy of the
    stored answer, so no caller can change another's)."""
    if not _MEMO:
        return fn(sysx, *args, **kwargs)
    try:
        key = hashlib.sha256(pickle.dumps((fn.__name__, sysx, args, sorted(kwargs.items())))).hexdigest()
    except Exception:  # something in the system that does not pickle: no memo, the same answer
        return fn(sysx, *args, **kwargs)
    memo = _MEMO[-1]
    if key not in memo:
        try:
            memo[key] = (True, fn(sysx, *args, **kwargs))
        except ExactSolveError as e:
            memo[key] = (False, e)
    ok, value = memo[key]
    if not ok:
        raise value
    return copy.deepcopy(value)


def exact_system(model, G: np.ndarray | None = None) -> FDSystem | None:
    """The exact frequency-domain system of a model, or None when it carries no tabulated Q(ik)."""
    gaf = getattr(model, "gaf", None)
    if gaf is None:
        return None
    try:
        shape = gaf(0.0).shape
    except Exception:
        return None
    if shape != (model.n, model.n + model.Mc.shape[1]):
        return None
    return FDSystem.from_model(model, G)


def unverified(reason: str, tol: dict | None = None) -> Verification:
    """A verification that could not be made (``ok: false`` with the reason)."""
    return Verification(ok=False, tolerance=dict(tol or TOLERANCE), reason=reason, checked=False, problems=[reason])


def _rel(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or b == 0:
        return None
    return float(a / b - 1.0)


def _same(s_q: float, s_w: float, e_q: float, e_w: float) -> float | None:
    """Distance of two crossings, or None when they are not the same crossing."""
    dq = abs(s_q / e_q - 1.0)
    if (s_w == 0.0) != (e_w == 0.0):
        return None
    dw = 0.0 if e_w == 0.0 else abs(s_w / e_w - 1.0)
    return dq + dw if dq <= SAME and dw <= SAME else None


def _match(ss: list[tuple[float, float, str]], ex: list) -> tuple[list[int | None], set[int]]:
    """Greedy nearest matching of state-space crossings ``(q, omega, direction)`` to exact ones."""
    pairs = []
    for i, (q, w, d) in enumerate(ss):
        for j, e in enumerate(ex):
            if e.direction != d:
                continue
            dist = _same(q, w, e.q, e.omega)
            if dist is not None:
                pairs.append((dist, i, j))
    match: list[int | None] = [None] * len(ss)
    used: set[int] = set()
    for _, i, j in sorted(pairs):
        if match[i] is None and j not in used:
            match[i] = j
            used.add(j)
    return match, used


def _qfmt(q: float | None, unit: str) -> str:
    return "none" if q is None else f"{q:.6g} {unit}"


def check_flutter(
    model,
    result,
    tol: dict,
    q_unit: str = "",
    full: bool | None = None,
    system: FDSystem | None = None,
) -> Verification:
    """Check a :class:`~omase.stability.flutter.FlutterResult` (fixed V, or matched when it has a density)."""
    sysx = system if system is not None else exact_system(model, result.G)
    if sysx is None:
        return unverified("no tabulated or analytic Q(ik) to check against (the model was built without a case)", tol)
    sysx = sysx.with_gains(result.G)
    full = (result.pencil.N <= FULL_LIMIT) if full is None else full
    matched = result.density is not None
    v = Verification(ok=True, tolerance=dict(tol), scope="full" if full else "critical points")
    v.n_start = len(result.unstable_roots_at_start)
    # The state-space crossings in the range the exact solution covers.
    if matched:
        V_max = float(np.sqrt(2.0 * result.q_max / result.density))
        v.omega_max = sysx.Q.k_max * V_max / sysx.b
    else:
        v.omega_max = sysx.omega_max
    ss = []
    outside = []
    floor = k_floor(sysx, sysx.Q.k_max, matched)
    for c in result.crossings:
        w = c.omega
        k = w * sysx.b / (float(np.sqrt(2 * c.t / result.density)) if matched else sysx.V)
        # Below the tables' lowest nonzero k a pair on the axis is non-oscillatory to their resolution (a real pair
        # at the origin that has merged, omega ~ 1e-3 rad/s): the exact solution sees it as a zero-frequency root.
        w = 0.0 if k < floor else w
        (ss if k <= sysx.Q.k_max * (1 + 1e-9) else outside).append((float(c.t), w, c.direction))
    seen = _as_resolved(result, ss)
    _beyond_tables(v, result, sysx, q_unit)
    for q, w, _ in outside:
        if result.q_f is not None and q == result.q_f:
            v.problems.append(
                f"q_f = {_qfmt(q, q_unit)} at {w:.5g} rad/s lies above the tabulated reduced frequencies "
                f"(k > {sysx.Q.k_max:g}): it cannot be verified"
            )
    if not full:
        return _critical_only(v, result, sysx, q_unit)
    start = float(result.sweep.t[0])  # the exact solution covers the range the state-space sweep covered
    if matched:
        ex = _memo(exact_matched, sysx, result.density, result.q_max, V_min=start)
    else:
        ex = _memo(exact_flutter, sysx, result.q_max, q_min=start)
    v.exact = ex
    v.q_f_exact, v.omega_f_exact, v.divergence_q_exact = ex.q_f, ex.omega_f, ex.divergence_q
    if matched:
        v.V_f_exact = ex.V_f
    v.q_f_error, v.omega_f_error = _rel(seen.q_f, ex.q_f), _rel(seen.omega_f, ex.omega_f)
    match, used = _match(ss, ex.crossings)
    limit = seen.q_f if seen.q_f is not None else result.q_max
    for j, e in enumerate(ex.crossings):
        if j not in used and e.direction == "unstable" and e.q < limit:
            v.missed.append({"q": e.q, "omega": e.omega})
    for (q, w, d), m in zip(ss, match):
        if m is None:
            v.spurious.append({"q": q, "omega": w, "direction": d})
    if seen.q_f != result.q_f:
        v.notes.append(
            f"the state-space q_f = {_qfmt(result.q_f, q_unit)} at {result.omega_f:.3g} rad/s lies below the "
            f"tables' lowest reduced frequency (k < {floor:g}): checked as the zero-frequency instability it is "
            "to their resolution"
        )
    _flutter_problems(v, seen, q_unit, tol)
    _start_check(v, result, sysx, q_unit)
    v.ok = not v.problems
    return v


def _as_resolved(result, ss: list[tuple[float, float, str]]):
    """The state-space answer as the exact check resolves it: ``result`` itself, or a copy whose q_f is the lowest
    crossing above the tables' lowest reduced frequency when its own lies below it (then counted with the
    zero-frequency ones)."""
    if result.q_f is None or not any(q == result.q_f and w == 0.0 for q, w, _ in ss):
        return result
    unstable = [(q, w) for q, w, d in ss if d == "unstable"]
    flut = [(q, w) for q, w in unstable if w > 0.0]
    zero = [q for q, w in unstable if w == 0.0] + ([] if result.divergence_q is None else [result.divergence_q])
    q_f, w_f = min(flut) if flut else (None, None)
    V_f = None if q_f is None or result.density is None else float(np.sqrt(2 * q_f / result.density))
    return replace(result, q_f=q_f, omega_f=w_f, divergence_q=min(zero), V_f=V_f)


def _beyond_tables(v: Verification, result, sysx: FDSystem, unit: str) -> None:
    """Roots the exact check cannot see: oscillatory roots above the top of the checked range k <= k_max at the
    lowest instability (else at the end of the sweep; at a matched point the range widens with V). Their
    aerodynamics are the fit's extrapolation, a crossing of theirs can be neither found nor refuted, so nothing
    that rests on them is verified (the case's tables must reach their reduced frequency)."""
    # Up to the lowest instability (the answer), else to the end of the sweep: roots far above q_f do not change it.
    t = np.asarray(result.sweep.t, float)
    limit = result.q_inst if result.q_inst is not None else result.q_max
    if result.density is not None:
        limit = float(np.sqrt(2 * limit / result.density))
    i = max(int(np.searchsorted(t, limit * (1 + 1e-12), side="right")) - 1, 0)
    lam = np.asarray(result.sweep.lam[i])
    rigid = set(result.rigid_branches)
    where = float(t[i])  # q, or V at a matched point
    V = where if result.density is not None else sysx.V
    for branch, root in enumerate(lam):
        k = float(root.imag * sysx.b / V)
        if branch in rigid or root.imag <= 0 or k <= sysx.Q.k_max * (1 + 1e-9):
            continue
        v.beyond_tables.append({"q" if result.density is None else "V": where, "omega": float(root.imag), "k": k})
    if v.beyond_tables:
        ks = [r["k"] for r in v.beyond_tables]
        at = f"q = {_qfmt(where, unit)}" if result.density is None else f"V = {where:.6g}"
        v.problems.append(
            f"{len(ks)} root(s) at {at} lie beyond the tabulated reduced frequencies: "
            f"k = {min(ks):.3g}{'' if len(ks) == 1 else f'-{max(ks):.3g}'} > {sysx.Q.k_max:g} "
            f"(omega up to {max(r['omega'] for r in v.beyond_tables):.5g} rad/s); the exact check cannot cover them: "
            "extend the case's tables to that k"
        )


def _flutter_problems(v: Verification, result, unit: str, tol: dict) -> None:
    matched = result.density is not None
    if (result.q_f is None) != (v.q_f_exact is None):
        v.problems.append(
            f"q_f = {_qfmt(result.q_f, unit)} (state space) but {_qfmt(v.q_f_exact, unit)} (exact, tabulated Q)"
        )
    elif result.q_f is not None:
        if abs(v.q_f_error) > tol["q_f"]:
            what = f"V_f = {result.V_f:.6g} vs {v.V_f_exact:.6g}, " if matched else ""
            v.problems.append(
                f"q_f = {_qfmt(result.q_f, unit)} (state space) vs {_qfmt(v.q_f_exact, unit)} (exact): "
                f"{what}{100 * v.q_f_error:+.2f} % (tolerance {100 * tol['q_f']:g} %)"
            )
        if abs(v.omega_f_error) > tol["omega_f"]:
            v.problems.append(
                f"omega_f = {result.omega_f:.6g} rad/s (state space) vs {v.omega_f_exact:.6g} rad/s (exact): "
                f"{100 * v.omega_f_error:+.2f} % (tolerance {100 * tol['omega_f']:g} %)"
            )
    dq, de = result.divergence_q, v.divergence_q_exact
    if (dq is None) != (de is None) or (dq is not None and abs(dq / de - 1) > tol["q_f"]):
        v.problems.append(f"divergence q = {_qfmt(dq, unit)} (state space) vs {_qfmt(de, unit)} (exact)")
    for m in v.missed:
        v.problems.append(
            f"missed: the exact solution goes unstable at q = {_qfmt(m['q'], unit)}, {m['omega']:.5g} rad/s, "
            "below the state-space q_f"
        )
    # A spurious crossing above the state-space q_f is listed, not an answer: only those below it fail.
    limit = result.q_f if result.q_f is not None else result.q_max
    for s in v.spurious:
        if s["q"] > limit:
            continue
        v.problems.append(
            f"spurious: the state space crosses ({s['direction']}) at q = {_qfmt(s['q'], unit)}, "
            f"{s['omega']:.5g} rad/s; the exact solution does not"
        )


def start_roots(result, k_max: float) -> list[tuple[complex, bool, float]]:
    """Roots unstable at the smallest q (or V) analysed: ``(root, rigid_body, k)`` with the reduced frequency
    ``k`` of the root there (beyond ``k_max`` the aerodynamics are the fit's extrapolation)."""
    V0 = float(result.sweep.t[0]) if result.density is not None else result.V
    b = result.b
    return [(lam, rigid, abs(lam.imag) * b / V0) for lam, rigid in result.unstable_roots_at_start]


def _start_check(v: Verification, result, sysx: FDSystem, unit: str) -> None:
    """Roots unstable at the smallest q analysed: rigid-body ones (flight mechanics) are listed apart; a root
    beyond the tabulated reduced frequencies sits in the fit's extrapolation (noted, not an answer);
    elastic ones must cross in the exact solution below the smallest q (or be unstable without airflow,
    where the state space is exact)."""
    roots = start_roots(result, sysx.Q.k_max)
    for lam, rigid, k in roots:
        where = f"{lam.real:.4g}{lam.imag:+.4g}i 1/s"
        if k > sysx.Q.k_max:
            v.notes.append(
                f"root {where} unstable at the smallest {'V' if result.density is not None else 'q'} analysed has "
                f"k = {k:.3g}, beyond the tabulated reduced frequencies (k <= {sysx.Q.k_max:g}): the fit's "
                "extrapolation, not verified"
            )
        elif rigid:
            v.notes.append(
                f"rigid-body (flight-mechanics) root {where} unstable at the smallest q analysed: listed apart"
            )
    elastic = [lam for lam, rigid, k in roots if not rigid and k <= sysx.Q.k_max]
    if not elastic or result.density is not None:
        return
    lam0, _, _ = eig_lr(*result.pencil.closed(0.0, result.G))
    scale = max(np.max(np.abs(lam0)), 1e-300)
    n0 = int(np.sum((lam0.real > 1e-9 * np.abs(lam0)) & (np.abs(lam0) > 1e-8 * scale) & (lam0.imag >= 0)))
    if len(elastic) <= n0:
        return
    q_lo = float(result.sweep.t[0])
    ex = _memo(exact_flutter, sysx, q_lo, q_min=1e-6 * q_lo)
    net = sum(1 if c.direction == "unstable" else -1 for c in ex.crossings)
    if n0 + net < len(elastic):
        v.problems.append(
            f"the state space has {len(elastic)} root(s) unstable at q = {q_lo:.4g} {unit} (the smallest q analysed); "
            f"the exact solution has {n0 + max(net, 0)}: an artefact of the rational approximation"
        )


def _critical_only(v: Verification, result, sysx: FDSystem, unit: str) -> Verification:
    """Large models: the exact crossing nearest the state-space flutter point only."""
    v.reason = "large model: the critical points only (no exact sweep, so missed crossings are not searched)"
    if result.q_f is None or result.density is not None:
        v.problems.append("large model without a state-space flutter point (or matched): nothing checked")
        v.ok = False
        return v
    e = refine_exact(sysx, result.q_f, result.omega_f)
    if e is None:
        v.problems.append(f"no exact crossing near the state-space q_f = {_qfmt(result.q_f, unit)}")
        v.ok = False
        return v
    v.q_f_exact, v.omega_f_exact = e.q, e.omega
    v.q_f_error, v.omega_f_error = _rel(result.q_f, e.q), _rel(result.omega_f, e.omega)
    _flutter_problems(v, result, unit, v.tolerance)
    # Divergence is not checked on the critical-points path; drop that line (it compares against nothing).
    v.problems = [p for p in v.problems if not p.startswith("divergence")]
    v.ok = not v.problems
    return v


def _exact_stable_at(v: Verification, q: float) -> bool | None:
    """Whether the exact loop is stable at q: the roots unstable from the start plus the net destabilising exact
    crossings below q (None without an exact sweep)."""
    return None if v.exact is None else _stable_below(v.exact.crossings, q, v.n_start)


def _stable_below(crossings, q: float, n_start: int = 0) -> bool:
    """No root in the right half-plane at q: ``n_start`` roots unstable at the sweep's first point plus the
    destabilising crossings below q, less the stabilising ones (each counted once per conjugate pair)."""
    return n_start + sum(1 if c.direction == "unstable" else -1 for c in crossings if c.q < q) <= 0


def unstable_count(pencil, q: float, G: np.ndarray) -> int:
    """Closed-loop roots in the right half-plane at q, one per conjugate pair (neutral roots at the origin and
    round-off on the axis left out, as the sweeps count them)."""
    lam = eig_lr(*pencil.closed(q, G))[0]
    live = ~at_origin(lam) & (lam.imag >= 0)
    return int(np.sum(live & (lam.real > NOISE * np.abs(lam))))


def margin_disagreement(
    key: str, value: float | None, omega: float | None, exact: tuple | None, tol: float, unit: str
) -> str | None:
    """How a state-space margin ``value`` at ``omega`` (None: no crossing in the searched range) disagrees with the
    exact ``(value, omega)`` (or None) of margin ``key`` (``gm_pos``, ...) beyond ``tol`` [dB or deg]; None when it
    agrees. A margin found within ``tol`` of the range's end (RANGE_END) agrees with none found."""
    if (value is None) != (exact is None):
        present = value if value is not None else exact[0]
        if abs(present - RANGE_END[key]) <= tol:
            return None
        a = "none" if value is None else f"{value:.3f} {unit} at {omega:.4g} rad/s"
        b = "none" if exact is None else f"{exact[0]:.3f} {unit} at {exact[1]:.4g} rad/s"
        return f"{a} (state space) vs {b} (exact)"
    if value is not None and abs(value - exact[0]) > tol:
        return (
            f"{value:.3f} {unit} (state space) vs {exact[0]:.3f} {unit} (exact): {value - exact[0]:+.3f} {unit} "
            f"(tolerance {tol:g} {unit})"
        )
    return None


def check_margins(model, mres, tol: dict, flutter_check: Verification | None = None, system: FDSystem | None = None):
    """Check a :class:`~omase.stability.margins.MarginsResult`: the exact broken-loop margins of every loop.

    Returns ``(loops, problems)``: the ``loops`` list of the verification object and one line per failure.
    """
    sysx = system if system is not None else exact_system(model, mres.G)
    loops, problems = [], []
    if sysx is None:
        return loops, ["margins: no tabulated or analytic Q(ik) to check against"]
    q = mres.q_design
    stable_exact = _exact_stable_at(flutter_check, q) if flutter_check is not None else None
    if stable_exact is None:
        # No flutter check to lean on: the exact sweep up to q_d says whether the exact loop is stable there as well
        # (a margin is a distance from a stable loop; a fit can make an unstable loop look stable, or the reverse).
        try:
            ex = _memo(exact_flutter, sysx, q)
            stable_exact = _stable_below(ex.crossings, q, unstable_count(mres.pencil, ex.q_min, mres.G))
        except (ExactSolveError, np.linalg.LinAlgError):
            stable_exact = None
    if stable_exact is None and not mres.stable:
        problems.append(
            f"the nominal loop is unstable at q_d = {q:g} in the state space; the exact solution could not be swept "
            "to q_d: not checked"
        )
    if stable_exact is True and not mres.stable:
        problems.append(
            f"the nominal loop is unstable at q_d = {q:g} in the state space but stable in the exact solution: "
            "the margins were not computed"
        )
    if stable_exact is False and mres.stable:
        where = f" (exact q_f = {flutter_check.q_f_exact:.6g})" if flutter_check is not None else ""
        problems.append(
            f"the nominal loop is stable at q_d = {q:g} in the state space but unstable in the exact solution"
            f"{where}: margins are not defined"
        )
    for lp in mres.loops:
        item = {"actuator": lp.actuator, "sensor": lp.sensor}
        ok = True
        if not mres.stable or stable_exact is False:
            for _, name, _ in MARGIN_KEYS:
                item[f"{name}_exact"] = None
            item["ok"] = bool(mres.stable == (stable_exact is not False))
            loops.append(item)
            continue
        try:
            ex = _memo(exact_margins, sysx, q, lp.i, lp.j)
        except ExactSolveError as e:
            problems.append(f"margins of {lp.actuator} <- {lp.sensor}: not checked: {e}")
            loops.append(item | {"ok": False})
            continue
        for key, name, tkey in MARGIN_KEYS:
            m, e = getattr(lp, key), ex[key]
            item[f"{name}_exact"] = None if e is None else e[0]
            item[f"{key}_omega_exact"] = None if e is None else e[1]
            unit = "dB" if tkey == "gm_db" else "deg"
            label = f"{name[:2].upper()}{'+' if 'pos' in key else '-'} of {lp.actuator} <- {lp.sensor}"
            problem = margin_disagreement(key, m.value, m.omega, e, tol[tkey], unit)
            if problem is not None:
                ok = False
                problems.append(f"{label}: {problem}")
        item["ok"] = ok
        loops.append(item)
    return loops, problems


def verify(
    model,
    flutter_result=None,
    margins_result=None,
    tolerance: dict | None = None,
    q_unit: str = "",
    full: bool | None = None,
) -> Verification:
    """The exact check of a flutter result and/or a margins result of ``model`` (one verification object)."""
    tol = dict(TOLERANCE if tolerance is None else tolerance)
    G = flutter_result.G if flutter_result is not None else margins_result.G
    sysx = exact_system(model, G)
    if sysx is None:
        return unverified("no tabulated or analytic Q(ik) to check against (the model was built without a case)", tol)
    if flutter_result is not None:
        v = check_flutter(model, flutter_result, tol, q_unit, full, sysx)
    else:
        v = Verification(ok=True, tolerance=tol)
    if margins_result is not None:
        fcheck = v if (flutter_result is not None and flutter_result.density is None) else None
        loops, problems = check_margins(model, margins_result, tol, fcheck, sysx.with_gains(margins_result.G))
        v.loops = loops
        v.problems += problems
    v.ok = v.checked and not v.problems
    return v


def check_disk(model, dres, tol: dict, system: FDSystem | None = None) -> tuple[list[dict], list[str]]:
    """The exact check of disk margins: each loop's and the multiloop disk size from the tabulated Q(ik)
    (:func:`omase.stability.frequency_domain.exact_disk_margins`); the disk-based gain margin within the gain
    tolerance and the phase margin within the phase tolerance. Returns ``(items, problems)``."""
    if not dres.stable:
        return [], []
    sysx = system if system is not None else exact_system(model, dres.G)
    if sysx is None:
        return [], ["disk margins: no tabulated or analytic Q(ik) to check against"]
    acts = [d.loop for d in dres.loops]
    # The exact search samples the state-space peaks and lightly damped roots: a narrow resonance the state space
    # found is then never missed between the exact grid's points.
    peaks = [d.omega for d in dres.loops] + ([dres.multi.omega] if dres.multi is not None else [])
    seeds = np.concatenate([peaks, dres.system.seeds])
    try:
        ea, em = exact_disk_margins(sysx, dres.q_design, acts, dres.sigma, seeds=seeds)
    except (ExactSolveError, np.linalg.LinAlgError) as e:
        return [], [f"disk margins: not checked: {e}"]
    names = [a.surface for a in model.actuators]
    items, problems = [], []
    pairs = [(f"loop {names[d.loop]}", d, a) for d, a in zip(dres.loops, ea)]
    if dres.multi is not None and em is not None:
        pairs.append(("all loops at once", dres.multi, em))
    for label, d, a in pairs:
        _, hi, pm = disk_geometry(a, dres.sigma)
        item = {"loop": label, "alpha_exact": a, "gm_high_db_exact": hi, "pm_deg_exact": pm, "ok": True}
        if d.gm_hi_db is not None and hi is not None and abs(d.gm_hi_db - hi) > tol["gm_db"]:
            item["ok"] = False
            problems.append(
                f"disk margin, {label}: {d.gm_hi_db:.3f} dB (state space) vs {hi:.3f} dB (exact), "
                f"tolerance {tol['gm_db']:g} dB"
            )
        if d.pm_deg is not None and pm is not None and abs(d.pm_deg - pm) > tol["pm_deg"]:
            item["ok"] = False
            problems.append(
                f"disk phase margin, {label}: {d.pm_deg:.2f} deg (state space) vs {pm:.2f} deg (exact), "
                f"tolerance {tol['pm_deg']:g} deg"
            )
        items.append(item)
    return items, problems
