"""Gain and phase margins at q_d for every nonzero gain, and their derivatives (Eq. 11-12, 31-39).

The loop is broken at ``G_ij`` only; all other gains stay closed. Gain margins scale
``G_ij = kappa G_ij,n`` (kappa from 1 up to 100 for the positive margin, down to 0.01 for the
negative one): ``GM = 20 log10(kappa*)`` (Eq. 11). Phase margins rotate ``G_ij = G_ij,n e^{i theta}``
with ``|theta| <= 180 deg``: ``PM = -(180/pi) theta*`` (Eq. 12), so the positive phase margin
comes from ``theta < 0``. With a complex gain the roots are not conjugate pairs; margins are read
from the critical root in the upper half-plane (docs/conventions.md). A margin without a crossing in
its range is ``None``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..statespace import ASEModel, Pencil, eigen_derivatives, pencil_eigen_derivatives
from .eigen import Crossing, at_origin, eig_lr, find_crossings, sweep
from .sensitivity import Derivatives, map_derivatives

DB = 20.0 / np.log(10.0)
DEG = 180.0 / np.pi
GAIN_RANGE = 100.0
# The end of each margin's search range (gain 1/GAIN_RANGE..GAIN_RANGE, phase +-180 deg) [dB or deg].
RANGE_END = {"gm_pos": DB * np.log(GAIN_RANGE), "gm_neg": -DB * np.log(GAIN_RANGE), "pm_pos": 180.0, "pm_neg": -180.0}
N_GAIN = 61
N_PHASE = 73


class GainFamily:
    """Closed loop at fixed q with ``G_ij`` scaled by ``e^t`` (``kind='gain'``) or rotated by
    ``e^{i t}`` (``kind='phase'``). ``axis_memo``: a dict shared by the families of one loop, where
    :func:`axis_parameters` keeps the return ratio's axis zeros of each kind (the same for both directions of t)."""

    def __init__(self, pencil: Pencil, q: float, G: np.ndarray, i: int, j: int, kind: str, axis_memo=None):
        self.pencil, self.q, self.G0, self.i, self.j, self.kind = pencil, q, G, i, j, kind
        self.axis_memo: dict | None = axis_memo
        self.real = kind == "gain"
        self.Gn = G[i, j]
        self.Bi = pencil.B[:, i]
        c = j if pencil.place is None else pencil.place.column(i, j)  # a filtered loop acts on its filter output
        self.Cvj, self.Caj = pencil.Cv[c], pencil.Ca[c]

    def factor(self, t: float) -> complex:
        return np.exp(t) if self.kind == "gain" else np.exp(1j * t)

    def gains(self, t: float) -> np.ndarray:
        G = self.G0.astype(complex if self.kind == "phase" else float, copy=True)
        G[self.i, self.j] = self.Gn * self.factor(t)
        return G

    def matrices(self, t: float):
        return self.pencil.closed(self.q, self.gains(t))

    def dmatrices(self, t: float):
        dg = self.Gn * self.factor(t) * (1.0 if self.kind == "gain" else 1j)
        dF = dg * np.outer(self.Bi, self.Cvj)
        dE = -dg * np.outer(self.Bi, self.Caj)
        return dF, dE

    def derivative_forms(self, t: float, yc: np.ndarray, x: np.ndarray) -> tuple[complex, complex]:
        """``(y^H dF/dt x, y^H dE/dt x)`` of the rank-one :meth:`dmatrices` without forming them (large models)."""
        dg = self.Gn * self.factor(t) * (1.0 if self.kind == "gain" else 1j)
        yB = yc @ self.Bi
        return dg * yB * (self.Cvj @ x), -dg * yB * (self.Caj @ x)


@dataclass
class Margin:
    """One margin: ``value`` in dB or deg, ``omega`` of the critical root, the crossing, and the
    parameter ``t*`` (ln kappa* or theta*). ``restoring``: the nominal loop is unstable and the value is
    the (signed, wrong-way) change that restores stability."""

    value: float | None = None
    omega: float | None = None
    t: float | None = None
    crossing: Crossing | None = None
    G_star: np.ndarray | None = None
    restoring: bool = False


@dataclass
class LoopMargins:
    """The four margins of the loop through gain ``G[i, j]``."""

    i: int
    j: int
    actuator: str
    sensor: str
    gain: float
    gm_pos: Margin = field(default_factory=Margin)
    gm_neg: Margin = field(default_factory=Margin)
    pm_pos: Margin = field(default_factory=Margin)
    pm_neg: Margin = field(default_factory=Margin)

    def to_json(self) -> dict:
        out = {"actuator": self.actuator, "sensor": self.sensor, "gain": self.gain}
        for key, unit in (("gm_pos", "db"), ("gm_neg", "db"), ("pm_pos", "deg"), ("pm_neg", "deg")):
            m = getattr(self, key)
            out[f"{key}_{unit}"] = m.value
            out[f"{key}_omega"] = m.omega
        return out


@dataclass
class MarginsResult:
    """Margins at ``q_design``. ``stable`` is False when the nominal closed loop is unstable there; the margins are
    then ``None`` or, when asked for (``margins(restoring=True)``), the signed change of the loop's gain or phase
    that restores stability (a negative GM+ or PM+: so many dB or degrees beyond the limit; a positive GM- or
    PM-), ``None`` where no change in that direction within the searched range does."""

    q_design: float
    loops: list[LoopMargins]
    stable: bool
    pencil: Pencil
    G: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def to_json(self) -> dict:
        return {"q_design": self.q_design, "loops": [lp.to_json() for lp in self.loops]}


CHUNKS = 4  # the range is swept in pieces, stopping at the first destabilising crossing


# Half-width of the bracket around a candidate, relative to the range: wide enough that Re(lambda) changes sign
# well above round-off (1e-4 |dlambda/dt| against 1e-9 |lambda|), narrow enough to hold one crossing.
BRACKET = 1e-4


def axis_parameters(fam: GainFamily, t_end: float) -> np.ndarray | None:
    """Every ``t`` between 0 and ``t_end`` at which a root of the family is on the imaginary axis, nearest 0 first
    (``None`` when the loop's return ratio cannot be formed: a singular ``E``).

    Breaking the loop at ``G_ij``: ``det(sE(t) - F(t)) = det(sE - F) (1 - (kappa - 1) g(s))`` with the return
    ratio ``g(s) = G_ij,n (C (sI - A)^-1 b + d)`` of the closed loop at ``kappa = 1`` (``A = E^-1 F``,
    ``b = E^-1 B_i``, ``C = Cv_j + Ca_j A``, ``d = Ca_j b``). A root is at ``s = i omega`` when
    ``kappa = 1 + 1/g(i omega)``: real for a gain margin (``Im g = 0``), of modulus one for a phase margin
    (``Re g = -1/2``). Those frequencies are the imaginary-axis zeros of ``g(s) - g(-s)`` and of
    ``g(s) + g(-s) + 1``: eigenvalues of one pencil of size 2N + 1 instead of a sweep of N x N eigen-solutions
    (the same crossings, each then refined on the family itself by :func:`_first_unstable`).
    """
    memo = fam.axis_memo
    if memo is not None and fam.kind in memo:  # the other direction of the same family: the same zeros
        found = memo[fam.kind]
    else:
        found = _axis_roots(fam)
        if memo is not None:
            memo[fam.kind] = found
    if found is None:
        return None
    roots, top = found
    out = []
    for w, g in roots:
        if g == 0 or not np.isfinite(g):
            continue
        kappa = 1.0 + 1.0 / g
        if fam.kind == "gain":
            if kappa.real <= 0 or w < 0:
                continue
            t = float(np.log(kappa.real))
        else:
            if w <= 1e-10 * top:  # a phase crossing is read in the upper half-plane
                continue
            t = float(np.angle(kappa))
        if 0.0 < t * np.sign(t_end) <= abs(t_end) * (1 + 1e-12):
            out.append(t)
    out.sort(key=abs)
    # One candidate per crossing: the zeros of a multiple root (a conjugate pair of the real family, a root at the
    # origin) give the same t to round-off.
    keep = [t for i, t in enumerate(out) if i == 0 or abs(t - out[i - 1]) > BRACKET * max(abs(t_end), 1.0)]
    return np.array(keep)


def _axis_roots(fam: GainFamily):
    """The imaginary-axis zeros of the family's return-ratio equation, each refined, with ``g`` there:
    ``([(omega, g), ...], largest |zero|)``, or None when the return ratio cannot be formed. They depend on the
    family's kind, not on the direction of ``t``: :func:`margins` keeps them for the family's other direction
    (``GainFamily.axis_memo``)."""
    F, E = fam.pencil.closed(fam.q, fam.G0)
    try:
        A = np.linalg.solve(E, F)
        b = np.linalg.solve(E, fam.Bi)
    except np.linalg.LinAlgError:
        return None
    C = fam.Cvj + fam.Caj @ A
    d = float(fam.Caj @ b)
    N = A.shape[0]
    gn = float(np.real(fam.Gn))
    sign = 1.0 if fam.kind == "gain" else -1.0
    M = np.zeros((2 * N + 1, 2 * N + 1))
    M[:N, :N], M[N : 2 * N, N : 2 * N] = A, -A
    M[:N, -1] = M[N : 2 * N, -1] = b
    M[-1, :N], M[-1, N : 2 * N] = gn * C, sign * gn * C
    M[-1, -1] = 0.0 if fam.kind == "gain" else 2.0 * gn * d + 1.0
    Id = np.eye(2 * N + 1)
    Id[-1, -1] = 0.0
    if not np.all(np.isfinite(M)):
        return None
    z = sla.eigvals(M, Id, check_finite=False)
    z = z[np.isfinite(z)]
    if not z.size:
        return [], 0.0
    top = float(np.max(np.abs(z)))
    # Near the axis: the zeros of a badly scaled pencil (filter states beside structural ones) are resolved to a
    # part in 1e4 only, so a wide net, each zero then refined on the scalar equation itself; a candidate that is
    # not a crossing is dropped by the check on the family.
    near = z[np.abs(z.real) <= 1e-2 * np.abs(z)]
    omega = np.unique(np.abs(near.imag))
    # The pencil's zeros come in pairs s, -conj(s) (g(s) - g(-s) and g(s) + g(-s) are even in s), which give the same
    # omega to round-off: one refinement each.
    if omega.size > 1:
        omega = omega[np.r_[True, np.diff(omega) > 1e-9 * omega[1:]]]
    eye = np.eye(N)
    # A real root through the origin (gain only): Im g(0) = 0 always, so s = 0 is a zero of g(s) - g(-s) whatever
    # kappa, and its kappa is 1 + 1/g(0). g(0) is read just off the origin: a neutral root there (a rigid-body
    # angle no sensor reads) makes sI - A singular at s = 0 and cancels from g only for s != 0.
    origin = []
    if fam.kind == "gain":
        eps = 1e-6 * max(1.0, float(np.median(np.abs(z))))
        with np.errstate(all="ignore"):
            origin = [(eps, complex(gn * (C @ np.linalg.solve(1j * eps * eye - A, b) + d)).real + 0j)]
    return origin + [_refined_axis_root(A, b, C, d, gn, fam.kind, float(w), eye) for w in omega], top


def _refined_axis_root(A, b, C, d, gn, kind, w, eye) -> tuple[float, complex]:
    """Newton on ``Im g(i omega) = 0`` (gain) or ``Re g(i omega) = -1/2`` (phase) from a zero of the pencil; the
    frequency reached and ``g`` there (the zero as it was when Newton does not settle near it)."""
    w0 = w
    # LAPACK's LU directly: the same factorisation and solves as scipy's lu_factor / lu_solve, without their
    # per-call checks (most of the cost at these sizes, and this runs ~10 times per candidate).
    getrf, getrs = sla.lapack.get_lapack_funcs(("getrf", "getrs"), (eye.astype(complex),))
    bc = np.asarray(b, complex)
    last = np.inf
    with np.errstate(all="ignore"):  # a zero on a pole of g (a cancelled root) gives inf: the caller drops it
        for _ in range(12):
            s = 1j * w
            lu, piv, _ = getrf(s * eye - A, overwrite_a=1)
            v, _ = getrs(lu, piv, bc)
            g = gn * (C @ v + d)
            gs = -gn * (C @ getrs(lu, piv, v)[0])  # dg/ds
            f, df = (g.imag, gs.real) if kind == "gain" else (g.real + 0.5, -gs.imag)
            step = f / df if df != 0 else np.inf
            if not np.isfinite(step):
                break
            w_new = abs(w - step)
            if abs(w_new - w0) > 0.1 * w0:  # wandered off to another zero (or none): keep the pencil's
                w = w0
                break
            # Converged, or stalled at round-off (a step that no longer shrinks, as at the high-frequency zeros where
            # g is 1e-3..1e-7 and the steps settle at 1e-13..1e-11 of omega; there were 12 LUs each).
            small = abs(step) <= 1e-9 * max(w, 1.0)
            if abs(w_new - w) <= 1e-14 * max(w, 1.0) or (small and abs(step) >= 0.5 * last):
                w = w_new
                break
            last = abs(step)
            w = w_new
        g = gn * (C @ np.linalg.solve(1j * w * eye - A, b) + d)
    return w, complex(g)


def _first_unstable(fam: GainFamily, t_end: float, n: int) -> Crossing | None:
    """First destabilising crossing in ``t`` from 0 to ``t_end``.

    The candidates come from the return ratio (:func:`axis_parameters`); each is bracketed by two eigen-solutions
    of the family a little before and after it and refined there (its direction, its eigenvectors for the
    derivatives), nearest 0 first. Without candidates (a singular mass matrix) the range is swept with ``n``
    grid points chunk by chunk instead.
    """
    cands = axis_parameters(fam, t_end)
    if cands is not None:
        return _first_unstable_at(fam, cands, t_end)
    return _first_unstable_swept(fam, t_end, n)


def _bracket(fam: GainFamily, t: float, t_end: float):
    """Two eigen-solutions of the family just before and after the candidate ``t`` (not before the nominal point)."""
    sgn, h = np.sign(t_end), BRACKET * max(abs(t_end), 1.0)
    ta = t - sgn * h
    return sweep(fam, np.array([0.0 if sgn * ta < 0 else ta, t + sgn * h]))


def _first_unstable_at(fam: GainFamily, cands: np.ndarray, t_end: float) -> Crossing | None:
    """The first candidate that is a destabilising crossing of the family (bracketed and refined)."""
    for t in cands:
        for c in find_crossings(fam, _bracket(fam, t, t_end), first_unstable_only=True):
            if c.direction == "unstable" and (fam.real or c.lam.imag > 0):
                return c
    return None


def _first_unstable_swept(fam: GainFamily, t_end: float, n: int) -> Crossing | None:
    """First destabilising crossing in ``t`` from 0 to ``t_end`` (``n`` grid points in all).

    Swept chunk by chunk (each chunk starts at the previous one's last point, so no sign change
    falls between chunks): a margin well inside the range costs only the chunks up to it.
    """
    grid = np.linspace(0.0, t_end, n)
    edges = np.linspace(0, n - 1, CHUNKS + 1).round().astype(int)
    for c0, c1 in zip(edges[:-1], edges[1:]):
        sw = sweep(fam, grid[c0 : c1 + 1])
        if c0 == 0 and sw.unstable_at_start:
            return None
        for c in find_crossings(fam, sw, first_unstable_only=True):
            if c.direction == "unstable" and (fam.real or c.lam.imag > 0):
                return c
    return None


def _restoring(fam: GainFamily, t_end: float, n: int) -> Crossing | None:
    """The first crossing from 0 towards ``t_end`` after which the closed loop is stable (the nominal is not): the
    gain factor or phase rotation that restores stability. The crossings are the return ratio's axis zeros
    (:func:`axis_parameters`), each bracketed and refined on the family; a sweep of ``n`` points when E is
    singular."""
    cands = axis_parameters(fam, t_end)
    if cands is None:
        return _restoring_swept(fam, t_end, n)
    for t in cands:
        c = _stabilising(fam, _bracket(fam, t, t_end), t_end)
        if c is not None:
            return c
    return None


def _restoring_swept(fam: GainFamily, t_end: float, n: int) -> Crossing | None:
    """:func:`_restoring` on a sweep of ``n`` points from 0 to ``t_end``."""
    return _stabilising(fam, sweep(fam, np.linspace(0.0, t_end, n)), t_end)


def _stabilising(fam: GainFamily, sw, t_end: float) -> Crossing | None:
    """The first stabilising crossing of the sweep after which the closed loop is stable."""
    step = 1e-6 * abs(t_end)
    for c in find_crossings(fam, sw):
        if c.direction != "stable" or not (fam.real or c.lam.imag > 0):
            continue
        if nominal_stable(fam.pencil, fam.q, fam.gains(c.t + np.sign(t_end) * step)):
            return c
    return None


# (key, kind, t_end, points) of the margin searches: for a stable nominal, towards instability; for an unstable
# one, the restoring searches run the other way (a restored GM+ comes from decreasing the gain: a negative margin).
SEARCHES = (
    ("gm_pos", "gain", np.log(GAIN_RANGE), N_GAIN),
    ("gm_neg", "gain", -np.log(GAIN_RANGE), N_GAIN),
    ("pm_pos", "phase", -np.pi, N_PHASE),
    ("pm_neg", "phase", np.pi, N_PHASE),
)


def nominal_stable(pencil: Pencil, q: float, G: np.ndarray) -> bool:
    """True when no root (other than neutral ones at the origin) is in the right half-plane."""
    return roots_stable(eig_lr(*pencil.closed(q, G))[0])


def roots_stable(lam: np.ndarray) -> bool:
    """:func:`nominal_stable` of given closed-loop roots: neutral roots at the origin (below 1e-8 of the largest)
    left out, every other one strictly in the left half-plane."""
    active = ~at_origin(lam)
    return bool(np.all(lam[active].real < 0))


def margins(
    model: ASEModel,
    q_design: float,
    G: np.ndarray | None = None,
    pencil: Pencil | None = None,
    loops: list[tuple[int, int]] | None = None,
    search: Pencil | None = None,
    refine: Callable[[Crossing, GainFamily], Crossing] | None = None,
    restoring: bool = False,
) -> MarginsResult:
    """Positive and negative gain and phase margins at ``q_design`` of every nonzero gain (or of the
    nonzero gains among ``loops``).

    ``search`` (default ``pencil``) is the pencil the nominal stability check and the gain and phase
    sweeps run on; ``refine(crossing, family)`` turns each first destabilising crossing found there into
    one of ``family``, the loop's family on ``pencil`` (the large-model path, :mod:`.reduced`).

    When the nominal loop is unstable no margin is defined (all ``None``) unless ``restoring``: then each
    margin is the signed change in its direction that restores stability (the optimiser's way back)."""
    pencil = model.pencil() if pencil is None else pencil
    search = pencil if search is None else search
    G = np.array(model.G if G is None else G, float)
    stable = nominal_stable(search, q_design, G)
    pairs = list(zip(*np.nonzero(G))) if loops is None else [(i, j) for i, j in loops if G[i, j] != 0]
    loops = []
    for i, j in pairs:
        lp = LoopMargins(int(i), int(j), model.actuators[i].surface, model.sensors[j].name, float(G[i, j]))
        loops.append(lp)
        if not stable and not restoring:
            continue
        axis_memo: dict = {}  # the return ratio's axis zeros, the same for both directions of a kind
        for key, kind, t_end, npts in SEARCHES:
            fam = GainFamily(pencil, q_design, G, int(i), int(j), kind)
            sfam = fam if search is pencil else GainFamily(search, q_design, G, i, j, kind)
            sfam.axis_memo = axis_memo  # the searched family's zeros, kept for its other direction
            c = _first_unstable(sfam, t_end, npts) if stable else _restoring(sfam, -t_end, npts)
            if c is None:
                continue
            if refine is not None:
                c = refine(c, fam)
            value = DB * c.t if kind == "gain" else -DEG * c.t
            setattr(lp, key, Margin(float(value), c.omega, float(c.t), c, fam.gains(c.t), restoring=not stable))
    return MarginsResult(float(q_design), loops, stable, pencil, G)


def _margin_map(loop: LoopMargins, key: str):
    """Linear map from dlambda*/dp to dMargin/dp at the margin's critical root, and the rule for
    the loop's own gain: Eq. 31 (GM) or the rotated Eq. 38 (PM)."""
    m: Margin = getattr(loop, key)
    c = m.crossing
    scale = DB if key.startswith("gm") else -DEG
    re_dt = c.dlam.real  # Re(dlambda*/dt) at the crossing (t = ln kappa or theta)

    def f(v):
        return scale * (-np.real(v) / re_dt)

    def own(d_own: complex) -> float:
        if key.startswith("gm"):
            return -DB / loop.gain  # Eq. 31: G* does not depend on G_ij,n
        return float(f(np.exp(1j * m.t) * d_own))  # d/dG_n at fixed theta (Eq. 38)

    return m, f, own


def margin_derivatives(res: MarginsResult, loop: LoopMargins, key: str) -> Derivatives | None:
    """Derivatives of one margin (dB or deg) with respect to every design variable and q_design.

    Gain margins: Eq. 31 for the loop's own gain, Eq. 35 otherwise
    (``dGM/dp = -(20/ln 10) (1/G*) Re(dlambda*/dp) / Re(dlambda*/dG_ij)``). Phase margins:
    Eq. 36-39 with ``dlambda*/dtheta = i G_n e^{i theta*} dlambda*/dG_ij`` (Eq. 38). The
    eigen-triplet is the critical root at ``(q_d, G*)``.
    """
    if getattr(loop, key).crossing is None:
        return None
    m, f, own = _margin_map(loop, key)
    c = m.crossing
    d = eigen_derivatives(res.pencil, res.q_design, m.G_star, c.lam, c.x, c.y)
    out = map_derivatives(d, f)
    out.G[loop.i, loop.j] = own(d.G[loop.i, loop.j])
    out.q_design = float(f(d.q))
    return out


def margin_pencil_derivatives(res: MarginsResult, loop: LoopMargins, key: str) -> dict[str, np.ndarray] | None:
    """Derivatives of one margin with respect to the pencil arrays ``E0, F0, B, Cv, Ca``, the gains
    ``G`` and ``q_design`` (the same maps as :func:`margin_derivatives`, for the OpenMDAO chain)."""
    if getattr(loop, key).crossing is None:
        return None
    m, f, own = _margin_map(loop, key)
    c = m.crossing
    dp = pencil_eigen_derivatives(res.pencil, res.q_design, m.G_star, c.lam, c.x, c.y)
    out = {k: np.asarray(f(v), float) for k, v in dp.items()}
    out["G"][loop.i, loop.j] = own(dp["G"][loop.i, loop.j])
    out["q_design"] = out.pop("q")
    return out
