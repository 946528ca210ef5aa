"""Eigen-solutions of the closed-loop pencil along a parameter, with mode tracking and crossings.

A *family* is the closed-loop pencil as a function of one real parameter ``t`` (dynamic
pressure for flutter, log gain scale or phase for margins). :func:`sweep` follows every root
along ``t`` (eigenvalue distance to a first-order prediction plus eigenvector correlation,
with step halving where the match is ambiguous and refinement where a root may rise to the
imaginary axis and fall back between points), and :func:`refine_crossing` finds where a tracked
root crosses ``Re = 0`` by a safeguarded Newton iteration with ``dlambda/dt`` (Eq. 16).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Protocol

import numpy as np
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment
from threadpoolctl import ThreadpoolController

from ..errors import CaseError, ConvergenceError


class Counter:
    """Counts eigen-solutions (the cost unit of a flutter or margin point)."""

    def __init__(self) -> None:
        self.n = 0


EIG_COUNT = Counter()


class Family(Protocol):
    """Closed-loop pencil ``(F(t), E(t))`` and its derivative with respect to ``t``."""

    real: bool  # conjugate-symmetric spectrum (real matrices)

    def matrices(self, t: float) -> tuple[np.ndarray, np.ndarray]: ...

    def dmatrices(self, t: float) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass
class EigenPoint:
    """Eigenvalues, right vectors ``X`` and pencil left vectors ``Y`` (columns) at ``t``, with
    ``dlam`` = dlambda/dt of every root."""

    t: float
    lam: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    dlam: np.ndarray

    @cached_property
    def Xn(self) -> np.ndarray:
        """The right vectors scaled to unit length (their correlation with another point's)."""
        return self.X / np.linalg.norm(self.X, axis=0)


def eig_lr(F: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues with right vectors ``x`` and pencil left vectors ``y`` of ``F x = lambda E x``.

    Solves the standard problem for ``E^-1 F`` (cheaper than QZ) and maps its left vectors
    ``w`` to the pencil's by ``E^H y = w`` (so ``y^H E x = w^H x``).
    """
    EIG_COUNT.n += 1
    lam, W, X = _geev(_system_matrix(F, E))
    Y = np.linalg.solve(E.conj().T, W)
    return lam, X, Y


def _system_matrix(F: np.ndarray, E: np.ndarray) -> np.ndarray:
    """``E^-1 F`` (one pencil or a stack of them), refused with a ConvergenceError when an input is not finite or E is
    singular."""
    if not (np.all(np.isfinite(F)) and np.all(np.isfinite(E))):
        raise ConvergenceError("eigen-solution of a matrix with NaN or infinite entries (an input is not finite)")
    A = np.linalg.solve(E, F)
    if not np.all(np.isfinite(A)):
        raise ConvergenceError("eigen-solution: the mass matrix of the closed loop is singular (E^-1 F not finite)")
    return A


_GEEV: dict[tuple[str, int], tuple] = {}


def _geev(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``scipy.linalg.eig(A, left=True, right=True)``, the same LAPACK call and the same result bit for bit,
    without its per-call checks and workspace query (a fifth of its cost at the sizes of a sweep, which makes
    thousands of these calls)."""
    key = (A.dtype.char, A.shape[0])
    if key not in _GEEV:
        geev, geev_lwork = sla.lapack.get_lapack_funcs(("geev", "geev_lwork"), (A,))
        work = geev_lwork(A.shape[0], compute_vl=1, compute_vr=1)  # (optimal workspace, info)
        _GEEV[key] = geev, int(np.real(work[0]))  # as scipy's eig rounds it in double precision
    geev, lwork = _GEEV[key]
    if np.iscomplexobj(A):
        lam, vl, vr, info = geev(A, lwork=lwork, compute_vl=1, compute_vr=1)
    else:
        wr, wi, vl, vr, info = geev(A, lwork=lwork, compute_vl=1, compute_vr=1)
        lam = wr + 1j * wi
        pair = wi > 0  # first column of each conjugate pair (LAPACK stores Re, Im in two real columns)
        pair[:-1] |= wi[1:] < 0
        vl, vr = _complex_vectors(vl, pair), _complex_vectors(vr, pair)
    if info != 0:
        raise ConvergenceError(f"eigen-solution: LAPACK geev did not converge (info {info})")
    return lam, vl, vr


def _complex_vectors(v: np.ndarray, pair: np.ndarray) -> np.ndarray:
    """Complex eigenvectors from geev's real storage: columns i, i+1 of a pair hold Re and Im of the first."""
    idx = np.flatnonzero(pair)
    out = v.astype(complex)
    out.imag[:, idx] = v[:, idx + 1]
    out[:, idx + 1] = np.conj(out[:, idx])
    return out


def eigen_point(family: Family, t: float) -> EigenPoint:
    """All roots at ``t`` with vectors and their derivatives with respect to ``t`` (Eq. 16)."""
    return eigen_points(family, [t])[0]


def eigen_points(family: Family, ts: list[float]) -> list[EigenPoint]:
    """:func:`eigen_point` at every ``t`` of ``ts``, with the pencils, the solves and the derivative contractions
    done on stacks of matrices (one call each instead of one per point: at the sizes of a sweep the per-call overhead
    is most of the cost). A family may offer ``matrices_many(ts)`` and ``dmatrices_many(ts)`` (stacks of shape
    (m, N, N)); otherwise its matrices are stacked point by point.

    ``dlambda/dt = y^H (dF - lambda dE) x / y^H E x`` (Eq. 16) costs no product with E: the pencil's left vector
    solves ``E^H y = w`` for the left vector ``w`` of ``E^-1 F``, so ``y^H E x = w^H x``; and only the rows where
    ``dF`` or ``dE`` has an entry take part in the numerator (for q, the structural rows of Eq. 22-23; for a gain,
    one actuator's).
    """
    if not len(ts):
        return []
    F, E = _stack(family, "matrices", ts)
    N = F.shape[-1]
    step = max(1, int(_STACK_BYTES // (16 * 6 * N * N)))  # bounded memory for large N
    if len(ts) > step:
        return [p for i in range(0, len(ts), step) for p in eigen_points(family, ts[i : i + step])]
    EIG_COUNT.n += len(ts)
    sols = [_geev(a) for a in _system_matrix(F, E)]
    lam = np.array([s[0] for s in sols])
    W = np.array([s[1] for s in sols])
    X = np.array([s[2] for s in sols])
    Y = np.linalg.solve(np.conj(np.swapaxes(E, 1, 2)), W)
    dF, dE = _stack(family, "dmatrices", ts)
    rows = np.flatnonzero(np.any(dF != 0.0, axis=(0, 2)) | np.any(dE != 0.0, axis=(0, 2)))
    Yr = np.conj(Y[:, rows, :])
    den = np.einsum("mji,mji->mi", np.conj(W), X)
    num = np.einsum("mri,mri->mi", Yr, dF[:, rows, :] @ X) - lam * np.einsum("mri,mri->mi", Yr, dE[:, rows, :] @ X)
    dlam = num / den
    return [EigenPoint(t, lam[i], X[i], Y[i], dlam[i]) for i, t in enumerate(ts)]


_STACK_BYTES = 256e6  # the stacks of one batch of eigen_points (about six complex N x N arrays per point)


def _stack(family: Family, name: str, ts: list[float]) -> tuple[np.ndarray, np.ndarray]:
    many = getattr(family, f"{name}_many", None)
    if many is not None:
        return many(np.asarray(ts, float))
    pairs = [getattr(family, name)(t) for t in ts]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def _match(prev: EigenPoint, cur: EigenPoint) -> tuple[np.ndarray, np.ndarray]:
    """Permutation of ``cur`` roots onto ``prev`` branches and each branch's cost of its assigned root (above
    :data:`AMBIGUOUS`: an ambiguous branch)."""
    dt = cur.t - prev.t
    pred = prev.lam + prev.dlam * dt
    N = pred.size
    if not N:
        return np.zeros(0, dtype=int), 0.0
    sep = np.abs(pred[:, None] - pred[None, :])
    np.fill_diagonal(sep, np.inf)
    scale = max(np.max(np.abs(pred)), 1e-300)
    nearest = np.min(sep, axis=1) if N > 1 else np.full(N, np.inf)
    s = np.maximum(nearest, 1e-9 * scale) if N > 1 else np.full(N, scale)
    dist = np.abs(pred[:, None] - cur.lam[None, :]) / s[:, None]
    mac = np.abs(prev.Xn.conj().T @ cur.Xn)
    # Within a cluster of repeated roots (identical actuators, uncoupled modes) the eigenvectors
    # are any basis of the shared eigenspace: their correlation means nothing, and the branches are
    # interchangeable, so only the distance counts there.
    repeated = nearest < 1e-7 * scale
    cost = dist + np.where(repeated[:, None], 0.0, 1.0 - mac)
    # Each branch's cheapest root, when those are all different, is the optimal assignment (every row at its
    # minimum); otherwise (close or repeated roots) the assignment problem decides.
    perm = np.argmin(cost, axis=1)
    if np.unique(perm).size != N:
        rows, cols = linear_sum_assignment(cost)
        perm = np.empty(N, dtype=int)
        perm[rows] = cols
    return perm, cost[np.arange(N), perm]


AMBIGUOUS = 0.6  # a branch whose matched root costs more than this is ambiguous: the step is halved


def _branch_point(
    prev: EigenPoint, cur: EigenPoint, perm: np.ndarray, ambiguous: np.ndarray
) -> tuple[int, int, bool] | None:
    """The two branches of a split or merger on the real axis, when they are all that is ambiguous between ``prev``
    and ``cur``: ``(r, s, clean)`` with ``r, s`` the two branches (rows of ``prev``), or None.

    Two real roots that meet and leave as a complex pair (or a pair that meets on the real axis and splits) pass a
    square-root branch point, ``lambda ~ lambda_0 +- c sqrt(t - t_0)``: the first-order prediction fails there at
    every step size, and the two real roots are equally close to both roots of the conjugate pair, so halving the
    step resolves nothing (down to the smallest step it cost 10-22 eigen-solutions per split on the AFW-like wing).
    ``clean``: the four roots lie on one side of the imaginary axis, farther from it than twice the largest distance
    between a root at one end and one at the other (each root moves monotonically away from the branch point, so
    none of them comes nearer the axis inside the interval than that): no crossing can hide in the interval.
    """
    rows = np.flatnonzero(ambiguous)
    if not 1 <= rows.size <= 2:
        return None
    r = int(rows[0])
    p, c = prev.lam[r], cur.lam[perm[r]]
    if p.imag == 0.0 and c.imag != 0.0:  # a merger: the partner is the row matched to the conjugate root
        hit = np.flatnonzero(cur.lam[perm] == np.conj(c))
    elif p.imag != 0.0 and c.imag == 0.0:  # a split: the partner is the conjugate root's row
        hit = np.flatnonzero(prev.lam == np.conj(p))
    else:
        return None
    if hit.size != 1 or hit[0] == r:
        return None
    s = int(hit[0])
    if not set(rows.tolist()) <= {r, s}:
        return None
    ends = np.array([prev.lam[r], prev.lam[s], cur.lam[perm[r]], cur.lam[perm[s]]])
    real_side = ends[:2] if p.imag == 0.0 else ends[2:]
    if np.any(real_side.imag != 0.0):
        return None
    move = np.max(np.abs(ends[:2, None] - ends[None, 2:]))
    clean = bool(np.all(np.sign(ends.real) == np.sign(ends[0].real)) and np.min(np.abs(ends.real)) > 2.0 * move)
    return r, s, clean


def _branch_point_convention(prev: EigenPoint, cur: EigenPoint, perm: np.ndarray, r: int, s: int) -> np.ndarray:
    """At a split or merger on the real axis the upper root of the pair continues the right real root (as
    :func:`omase.plots` draws it): the match there is a tie that round-off would otherwise decide."""
    perm = perm.copy()
    a, b = perm[r], perm[s]
    if prev.lam[r].imag == 0.0:  # merger: the right real root goes on as the upper root
        right = r if prev.lam[r].real >= prev.lam[s].real else s
        upper = a if cur.lam[a].imag > 0 else b
        perm[right], perm[s if right == r else r] = upper, (b if upper == a else a)
    else:  # split: the upper root goes on as the right real root
        upper = r if prev.lam[r].imag > 0 else s
        right = a if cur.lam[a].real >= cur.lam[b].real else b
        perm[upper], perm[s if upper == r else r] = right, (b if right == a else a)
    return perm


def _permute(p: EigenPoint, perm: np.ndarray) -> EigenPoint:
    q = EigenPoint(p.t, p.lam[perm], p.X[:, perm], p.Y[:, perm], p.dlam[perm])
    if "Xn" in p.__dict__:
        q.__dict__["Xn"] = p.Xn[:, perm]
    return q


@dataclass
class Crossing:
    """A root on the imaginary axis at ``t``: ``direction`` is 'unstable' when Re(lambda) grows
    through zero with ``t`` increasing away from the sweep start, else 'stable'."""

    t: float
    lam: complex
    x: np.ndarray
    y: np.ndarray
    dlam: complex
    direction: str
    branch: int
    n_eig: int = 0
    refined: bool = True  # False: a reduced-model crossing the full-model refinement could not converge on

    @property
    def omega(self) -> float:
        return float(abs(self.lam.imag))


@dataclass
class Sweep:
    """Tracked roots: ``t`` (nt,), ``lam`` and ``dlam`` (nt, N) in branch order."""

    t: np.ndarray
    lam: np.ndarray
    dlam: np.ndarray
    points: list[EigenPoint]
    neutral: np.ndarray
    crossings: list[Crossing] = field(default_factory=list)
    unstable_at_start: list[int] = field(default_factory=list)


def _hermite_max(g0: float, g1: float, s0: float, s1: float, h: float) -> float:
    """Largest value of the cubic Hermite interpolant on [0, h] of values g and slopes s."""
    m0, m1 = s0 * h, s1 * h
    # p(u) = a u^3 + b u^2 + m0 u + g0 on u in [0, 1]
    a = 2 * g0 - 2 * g1 + m0 + m1
    b = -3 * g0 + 3 * g1 - 2 * m0 - m1
    cand = [0.0, 1.0] + [u for u in _stationary(3 * a, 2 * b, m0) if 0 < u < 1]
    return max(a * u**3 + b * u**2 + m0 * u + g0 for u in cand)


def _stationary(A: float, B: float, C: float) -> list[float]:
    """Real roots of ``A u^2 + B u + C`` in closed form (np.roots costs 0.1 ms a call, and a sweep makes
    thousands); a double root within 1e-12 of real counts once, a pair further off the real axis not."""
    if A == 0.0:
        return [-C / B] if B != 0.0 else []
    disc = B * B - 4.0 * A * C
    if disc < 0.0:
        return [-B / (2.0 * A)] if np.sqrt(-disc) < 2e-12 * abs(A) else []
    q = -0.5 * (B + np.copysign(np.sqrt(disc), B))  # no cancellation between B and the root
    return [q / A, C / q] if q != 0.0 else [0.0]


def blas_threads():
    """BLAS threads for the small dense eigenproblems of a sweep: one (``OMASE_BLAS_THREADS``) is
    fastest, a 100 x 100 eig takes 3 x longer on two threads than on one (``omase bench``)."""
    global _CONTROLLER
    if _CONTROLLER is None:  # inspecting the loaded libraries costs ~1 ms: once per process
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=blas_thread_count(), user_api="blas")


def on_blas_threads(fn: Callable) -> Callable:
    """``fn`` run under :func:`blas_threads` (the large-model path: its LU factorisations, Arnoldi iterations and
    refinements are 2 x slower on two BLAS threads than on one on this project's 2-core machine, as the sweeps)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with blas_threads():
            return fn(*args, **kwargs)

    return wrapper


def blas_thread_count() -> int:
    """``OMASE_BLAS_THREADS`` (default 1): a positive integer, else a CaseError naming the variable (exit 2)."""
    text = os.environ.get("OMASE_BLAS_THREADS", "1")
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= 1024:
        raise CaseError("OMASE_BLAS_THREADS", "", f"must be a whole number of threads, 1 to 1024; got {text!r}")
    return n


_CONTROLLER = None


def sweep(
    family: Family,
    t_grid: np.ndarray,
    max_rounds: int = 8,
    min_step: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Sweep:
    """:func:`_sweep` with the BLAS thread limit of :func:`blas_threads`."""
    with blas_threads():
        return _sweep(family, t_grid, max_rounds, min_step, progress)


def _sweep(
    family: Family,
    t_grid: np.ndarray,
    max_rounds: int = 8,
    min_step: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Sweep:
    """Track every root of ``family`` over ``t_grid`` (monotone) and list its axis crossings.

    Intervals are halved where the branch match is ambiguous (except across a split or merger on the real axis away
    from the imaginary axis, which no step resolves: :func:`_branch_point`), and where a root's Hermite
    interpolant (values and exact slopes) rises near the axis between two stable points, so a
    hump mode that goes unstable and back between grid points is caught.
    """
    t_grid = np.asarray(t_grid, float)
    span = abs(t_grid[-1] - t_grid[0])
    min_step = span * 1e-6 if min_step is None else min_step
    cache: dict[float, EigenPoint] = {}

    def at(t: float) -> EigenPoint:
        if t not in cache:
            cache[t] = eigen_point(family, t)
            if progress is not None:
                progress(len(cache), len(ts))
        return cache[t]

    ts = list(t_grid)
    cache.update(zip(ts, eigen_points(family, ts)))  # the initial grid in one batch
    if progress is not None:
        progress(len(cache), len(ts))
    for rnd in range(max_rounds + 1):
        # Tracking pass with step halving where ambiguous.
        pts = [at(ts[0])]
        i = 1
        while i < len(ts):
            cur = at(ts[i])
            perm, cost = _match(pts[-1], cur)
            ambiguous = cost > AMBIGUOUS
            if np.any(ambiguous):
                bp = _branch_point(pts[-1], cur, perm, ambiguous)
                if bp is not None:
                    perm = _branch_point_convention(pts[-1], cur, perm, bp[0], bp[1])
                if (bp is None or not bp[2]) and abs(ts[i] - ts[i - 1]) > 2 * min_step:
                    ts.insert(i, 0.5 * (ts[i - 1] + ts[i]))
                    continue
            pts.append(_permute(cur, perm))
            i += 1
        lam = np.array([p.lam for p in pts])
        dlam = np.array([p.dlam for p in pts])
        neutral = _neutral(lam)
        # Refinement where a root may touch the axis between points.
        new = []
        g = lam.real
        sgn = np.sign(ts[-1] - ts[0])
        slope = dlam.real * sgn
        h = np.abs(np.diff(ts))
        # Candidates (a stable root rising at one end and falling at the next), found on the whole grid at once;
        # only those get the Hermite interpolant.
        cand = (g[:-1] < 0) & (g[1:] < 0) & (slope[:-1] > 0) & (slope[1:] < 0) & ~neutral
        cand &= (h > 2 * min_step)[:, None]
        for j in np.flatnonzero(np.any(cand, axis=1)):
            for r in np.flatnonzero(cand[j]):
                g0, g1 = g[j, r], g[j + 1, r]
                peak = _hermite_max(g0, g1, slope[j, r], slope[j + 1, r], h[j])
                if peak > -0.25 * max(abs(g0), abs(g1)):
                    new.append(0.5 * (ts[j] + ts[j + 1]))
                    break
        if not new or rnd == max_rounds:  # points are only added when another tracking pass follows
            break
        ts = sorted(set(ts) | set(new), reverse=bool(sgn < 0))
    result = Sweep(np.array([p.t for p in pts]), lam, dlam, pts, neutral)
    # A root at the origin to round-off at the start has no sign: a rigid-body displacement whose branch is not
    # neutral over the whole sweep (its branch and a real root that crosses the origin beside it swap there) is not
    # unstable.
    start = ~neutral & ~at_origin(lam[0], np.max(np.abs(lam))) & (_sign(lam[0]) > 0)
    result.unstable_at_start = [int(r) for r in np.flatnonzero(start)]
    return result


# A root whose modulus is below this fraction of the spectrum's largest is at the origin to round-off (a rigid-body
# displacement, a neutral integrator): it has no sign, no damping and no crossing of its own.
ORIGIN = 1e-8


def at_origin(lam: np.ndarray, scale: float | None = None) -> np.ndarray:
    """Which roots are at the origin to round-off: ``|lambda| < ORIGIN * scale``, ``scale`` the largest
    ``|lambda|`` of ``lam`` unless given."""
    lam = np.asarray(lam)
    if scale is None:
        scale = float(np.max(np.abs(lam))) if lam.size else 0.0
    return np.abs(lam) < ORIGIN * max(scale, 1e-300)


# Relative damping below this is round-off: a root that never leaves the axis by more (a mode the
# aerodynamics do not reach, an undamped structural root) cannot cross it.
NOISE = 1e-9


def _sign(lam: np.ndarray) -> np.ndarray:
    """Sign of Re(lambda) with round-off (|Re| < NOISE |lambda|) counted as zero."""
    return np.where(np.abs(lam.real) <= NOISE * np.abs(lam), 0.0, np.sign(lam.real))


def _neutral(lam: np.ndarray) -> np.ndarray:
    """Branches at the origin for every t, or on the imaginary axis (to round-off) for every t."""
    origin = np.all(at_origin(lam), axis=0)
    on_axis = np.all(_sign(lam) == 0, axis=0)
    return origin | on_axis


def find_crossings(family: Family, sw: Sweep, first_unstable_only: bool = False) -> list[Crossing]:
    """:func:`_find_crossings` with the BLAS thread limit of :func:`blas_threads`."""
    with blas_threads():
        return _find_crossings(family, sw, first_unstable_only)


def _find_crossings(family: Family, sw: Sweep, first_unstable_only: bool = False) -> list[Crossing]:
    """Refine every sign change of Re(lambda) of a non-neutral branch (upper half-plane or real).

    With ``first_unstable_only`` the search stops at the first destabilising crossing (margins).
    """
    out: list[Crossing] = []
    lam = sw.lam
    scale = max(np.max(np.abs(lam)), 1e-300)
    tol_im = 1e-7 * scale
    for j in range(len(sw.t) - 1):
        found_here = []
        sg = _sign(lam[j : j + 2])
        for r in np.flatnonzero(~sw.neutral):
            a, b = lam[j, r], lam[j + 1, r]
            if sg[0, r] * sg[1, r] >= 0:  # a crossing goes from significantly stable to unstable
                continue
            # Conjugate mirror of an upper-half-plane crossing: skip (real families only).
            if family.real and a.imag < -tol_im and b.imag < -tol_im:
                continue
            if not family.real and a.imag <= tol_im and b.imag <= tol_im:
                continue
            c = refine_crossing(family, sw.points[j], sw.points[j + 1], r)
            if family.real and c.lam.imag < -tol_im:
                continue
            # A real root crossing at the origin (divergence): real at both ends of the bracket. Beside a
            # neutral root at the origin the pair is numerically double there and the refined root may carry
            # a tiny imaginary part; it is still a real crossing.
            real_ends = abs(a.imag) <= tol_im and abs(b.imag) <= tol_im
            if family.real and (abs(c.lam.imag) <= tol_im or real_ends):
                c.lam = complex(c.lam.real, 0.0)
                # A conjugate pair this close to the real axis crosses as one: its two branches give the same
                # t to round-off (one instability, not two).
                if any(o.lam.imag == 0.0 and abs(o.t - c.t) <= 1e-9 * max(abs(c.t), 1e-300) for o in found_here):
                    continue
            found_here.append(c)
        found_here.sort(key=lambda c: abs(c.t - sw.t[0]))
        out.extend(found_here)
        if first_unstable_only and any(c.direction == "unstable" for c in found_here):
            break
    return out


def _refine_beside_origin(
    family: Family, pa: EigenPoint, pb: EigenPoint, r: int, direction: str, rtol: float, n0: int, max_iter: int = 60
) -> Crossing | None:
    """A real root crossing the origin beside neutral roots there (rigid-body displacements: zero for every t), or
    None when the bracket is not that case.

    Where the branch crosses, it and the neutral roots are numerically a multiple root at zero: value and
    eigenvector no longer tell them apart, and a refinement that picks a root per iterate can follow a neutral one
    to the end of its bracket (a divergence reported at a sweep point). The sum of the roots of the cluster near the
    origin (the branch and the neutral roots: a smooth function of t even where they meet) is refined instead, by
    the Illinois variant of regula falsi on the bracket. At the crossing the branch's eigenvectors are resolved
    within the cluster's (a semi-simple multiple root: the computed vectors of the roots there are any mix of the
    branch's and the neutral ones'), so that Eq. 18 gets the branch's own."""
    la, lb = pa.lam, pb.lam
    if abs(la[r].imag) > 1e-12 * max(abs(la[r]), 1e-300) or abs(lb[r].imag) > 1e-12 * max(abs(lb[r]), 1e-300):
        return None
    neutral = at_origin(la) & at_origin(lb)
    neutral[r] = False
    if not neutral.any():
        return None
    rest = np.ones(la.size, bool)
    rest[r] = False
    rest &= ~neutral
    # The cluster: every root within rho of the origin; rho halfway to the nearest other root at either end.
    rho = 0.5 * min(np.min(np.abs(la[rest]), initial=np.inf), np.min(np.abs(lb[rest]), initial=np.inf))
    if not rho > 2.0 * max(abs(la[r]), abs(lb[r])):
        return None
    size = int(neutral.sum()) + 1

    def cluster(t):
        F, E = family.matrices(t)
        lam, X, Y = eig_lr(F, E)
        inside = np.flatnonzero(np.abs(lam) < rho)
        return (float(np.sum(lam[inside]).real), lam, X, Y, inside, E) if inside.size == size else None

    ta, tb = pa.t, pb.t
    ga, gb = float(np.sum(la[neutral]).real + la[r].real), float(np.sum(lb[neutral]).real + lb[r].real)
    if ga * gb >= 0:
        return None
    side = 0
    for _ in range(max_iter):
        t = (ta * gb - tb * ga) / (gb - ga)
        got = cluster(t)
        if got is None:  # another root came near the origin: the general refinement decides
            return None
        g, lam, X, Y, inside, E = got
        if abs(tb - ta) <= rtol * max(abs(t), 1.0) or g == 0.0:
            # At the crossing the root is at the origin (the cluster's sum is zero to rtol), a semi-simple multiple
            # root: the vectors of the branch are the combinations of the cluster's that diagonalise d/dt of the
            # pencil there, the branch the one that moves (the neutral roots' derivative is zero).
            dF, _ = family.dmatrices(t)
            X2, Y2 = X[:, inside], Y[:, inside]
            mu, wl, vr = sla.eig(Y2.conj().T @ dF @ X2, Y2.conj().T @ E @ X2, left=True, right=True)
            k = int(np.argmax(np.abs(mu)))
            x, y = X2 @ vr[:, k], Y2 @ wl[:, k]
            dl = (y.conj() @ (dF @ x)) / (y.conj() @ (E @ x))
            return Crossing(t, 0j, x, y, complex(dl), direction, r, EIG_COUNT.n - n0)
        if g * ga > 0:
            ta, ga = t, g
            if side == -1:
                gb *= 0.5
            side = -1
        else:
            tb, gb = t, g
            if side == 1:
                ga *= 0.5
            side = 1
    return None


def refine_crossing(
    family: Family, pa: EigenPoint, pb: EigenPoint, r: int, rtol: float = 1e-10, max_iter: int = 40
) -> Crossing:
    """Safeguarded Newton on ``Re lambda_r(t) = 0`` inside the bracket ``[pa.t, pb.t]``.

    Each iterate picks the root nearest the branch's prediction (with eigenvector correlation);
    a Newton step leaving the bracket is replaced by bisection. Converged when the step is below
    ``rtol`` relative to ``t`` (absolute ``rtol`` for |t| < 1).
    """
    n0 = EIG_COUNT.n
    ta, tb = pa.t, pb.t
    ga, gb = pa.lam[r].real, pb.lam[r].real
    direction = "unstable" if (gb > ga) else "stable"
    if family.real:
        c = _refine_beside_origin(family, pa, pb, r, direction, rtol, n0)
        if c is not None:
            return c
    ref = pa if abs(ga) < abs(gb) else pb
    t_ref, lam_ref, x_ref, dl_ref = ref.t, ref.lam[r], ref.X[:, r], ref.dlam[r]
    # First guess: Newton from the end nearer the axis, kept inside the bracket.
    t = t_ref - lam_ref.real / dl_ref.real if dl_ref.real != 0 else 0.5 * (ta + tb)
    if not (min(ta, tb) < t < max(ta, tb)):
        t = ta - ga * (tb - ta) / (gb - ga)
    for _ in range(max_iter):
        F, E = family.matrices(t)
        lam, X, Y = eig_lr(F, E)
        # The branch's root: nearest the first-order prediction, with eigenvector correlation.
        pred = lam_ref + dl_ref * (t - t_ref)
        Xn = X / np.linalg.norm(X, axis=0)
        xr = x_ref / np.linalg.norm(x_ref)
        cost = np.abs(lam - pred) / max(abs(pred), 1e-300) + (1.0 - np.abs(xr.conj() @ Xn))
        i = int(np.argmin(cost))
        x, y, li = X[:, i], Y[:, i], lam[i]
        dF, dE = family.dmatrices(t)
        dl = (y.conj() @ (dF @ x) - li * (y.conj() @ (dE @ x))) / (y.conj() @ (E @ x))
        g = li.real
        if np.sign(g) == np.sign(ga):
            ta, ga = t, g
        else:
            tb, gb = t, g
        t_new = t - g / dl.real if dl.real != 0 else np.inf
        if not np.isfinite(t_new) or not (min(ta, tb) <= t_new <= max(ta, tb)):
            t_new = 0.5 * (ta + tb)
        tol = rtol * max(abs(t), 1.0)
        if abs(t_new - t) <= tol:
            lam_star = li + dl * (t_new - t)
            return Crossing(t_new, complex(lam_star), x, y, complex(dl), direction, r, EIG_COUNT.n - n0)
        t_ref, lam_ref, x_ref, dl_ref = t, li, x, dl
        t = t_new
    return bisect_crossing(family, pa, pb, r, direction, rtol, n0)


def bisect_crossing(
    family: Family, pa: EigenPoint, pb: EigenPoint, r: int, direction: str, rtol: float, n0: int, max_iter: int = 80
) -> Crossing:
    """Fallback when Newton does not settle (close or coalescing roots make it jump): bisection on the
    bracket, the branch's root at each midpoint being the one nearest the interpolation of the ends."""
    ta, tb = pa.t, pb.t
    la, lb = pa.lam[r], pb.lam[r]
    xa = pa.X[:, r] / np.linalg.norm(pa.X[:, r])
    ga = la.real
    for _ in range(max_iter):
        t = 0.5 * (ta + tb)
        F, E = family.matrices(t)
        lam, X, Y = eig_lr(F, E)
        pred = la + (lb - la) * (t - ta) / (tb - ta)
        Xn = X / np.linalg.norm(X, axis=0)
        cost = np.abs(lam - pred) / max(abs(pred), abs(la), abs(lb), 1e-300) + (1.0 - np.abs(xa.conj() @ Xn))
        i = int(np.argmin(cost))
        if np.sign(lam[i].real) == np.sign(ga):
            ta, la, xa = t, lam[i], Xn[:, i]
        else:
            tb, lb = t, lam[i]
        if abs(tb - ta) <= rtol * max(abs(t), 1.0):
            x, y, li = X[:, i], Y[:, i], lam[i]
            dF, dE = family.dmatrices(t)
            dl = (y.conj() @ (dF @ x) - li * (y.conj() @ (dE @ x))) / (y.conj() @ (E @ x))
            return Crossing(t, complex(li), x, y, complex(dl), direction, r, EIG_COUNT.n - n0)
    raise ConvergenceError(
        f"crossing refinement (Newton, then bisection) did not converge between t = {pa.t:.6g} and {pb.t:.6g}"
    )
