"""Rational function approximation of tabulated aerodynamic matrices ``Q(ik)`` (Eq. 2-3).

Both methods return the paper's minimum-state form (Eq. 2)::

    Q~(s) = A0 + A1 s + A2 s^2 + D (s I - R)^-1 E s,     s = s_bar = i k

with ``R`` diagonal and negative. Roger's approximation with lags ``gamma_1..gamma_L`` is the
special case ``D = [I I ... I]``, ``R = diag(-gamma_1 I, ..., -gamma_L I)``, ``E`` the stacked lag
matrices, so one state-space assembly serves both (Roger has ``n L`` aerodynamic states).

The minimum-state fit (Karpel, J. Guidance 1990) alternates weighted least squares: with ``D``
fixed, each column of ``[A1; A2; E]`` is a linear least-squares problem; with ``E`` fixed, each
row of ``[A1, A2, D]``. Each half step minimises the same weighted error over its unknowns while
the previous values stay feasible, so the error never increases. ``A0 = Q(0)`` makes the fit exact
at k = 0; equality constraints make it exact at chosen ``exact_k`` as well.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

DEFAULT_N_LAGS = 4


def default_lags(n_lags: int, k_max: float = 1.0) -> np.ndarray:
    """Lag roots ``gamma_i = 1.7 k_max (i / (n + 1))^2`` (docs/benchmarks.md section 5), as ``-R``.

    ``k_max`` is the top of the reduced-frequency range of interest; cases default to
    ``min(1, largest tabulated k)`` (the rule's k_max = 1 of the ZAERO example).
    """
    i = np.arange(1, n_lags + 1)
    return 1.7 * k_max * (i / (n_lags + 1.0)) ** 2


@dataclass
class RFA:
    """Rational approximation in minimum-state form (Eq. 2), partitioned as in Eq. 3.

    ``A0, A1, A2`` are (n, n + nc); ``D`` (n, nL); ``E`` (nL, n + nc); ``R`` (nL,) the negative
    diagonal of ``[R]``. ``lags`` are the distinct lag roots ``-R`` given to the fit.
    """

    method: str
    lags: np.ndarray
    A0: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    D: np.ndarray
    E: np.ndarray
    R: np.ndarray
    n: int
    error: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    history: np.ndarray = field(default_factory=lambda: np.zeros(0))
    iterations: int = 0
    source_hash: str = ""
    exact_k: np.ndarray = field(default_factory=lambda: np.zeros(0))
    provenance: str = ""  # JSON: how the fit was made and verified (the automatic fit's report)
    settings: str = ""  # JSON: the settings it was made with (fit_settings)
    fit_hash: str = ""  # hash of the arrays, data hash and settings (fit_hash)

    @property
    def n_states(self) -> int:
        """Number of aerodynamic states ``x_a``."""
        return self.R.size

    def evaluate(self, k: np.ndarray) -> np.ndarray:
        """``Q~(ik)`` of shape (nk, n, n + nc)."""
        s = 1j * np.atleast_1d(np.asarray(k, dtype=float))
        lag = s[:, None] / (s[:, None] - self.R[None, :])  # (nk, nL): s / (s - R)
        Q = (
            self.A0[None]
            + s[:, None, None] * self.A1[None]
            + (s * s)[:, None, None] * self.A2[None]
            + np.einsum("ir,kr,rj->kij", self.D, lag, self.E)
        )
        return Q

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Arrays for an NPZ file (see :func:`rfa_from_arrays`)."""
        return {
            "method": np.array(self.method),
            "lags": self.lags,
            "A0": self.A0,
            "A1": self.A1,
            "A2": self.A2,
            "D": self.D,
            "E": self.E,
            "R": self.R,
            "n": np.array(self.n),
            "error": self.error,
            "history": self.history,
            "iterations": np.array(self.iterations),
            "source_hash": np.array(self.source_hash),
            "exact_k": self.exact_k,
            "provenance": np.array(self.provenance),
            "settings": np.array(self.settings),
            "fit_hash": np.array(self.fit_hash),
        }


def rfa_from_arrays(data: dict[str, np.ndarray]) -> RFA:
    """Inverse of :meth:`RFA.to_arrays`."""
    return RFA(
        method=str(data["method"]),
        lags=np.asarray(data["lags"], float),
        A0=data["A0"],
        A1=data["A1"],
        A2=data["A2"],
        D=data["D"],
        E=data["E"],
        R=data["R"],
        n=int(data["n"]),
        error=data["error"],
        history=data["history"],
        iterations=int(data["iterations"]),
        source_hash=str(data["source_hash"]),
        exact_k=np.asarray(data["exact_k"], float),
        provenance=str(data["provenance"]) if "provenance" in data else "",
        settings=str(data["settings"]) if "settings" in data else "",
        fit_hash=str(data["fit_hash"]) if "fit_hash" in data else "",
    )


def normalised_weights(Q: np.ndarray, floor: float = 1e-3) -> np.ndarray:
    """Default weights: each term weighted by ``1 / max_k |Q_ij(ik)|``, so every term's error is
    relative to its own size; a floor at ``floor * max |Q|`` keeps near-zero terms from dominating."""
    peak = np.max(np.abs(Q), axis=0)
    peak = np.maximum(peak, floor * np.max(peak))
    return np.broadcast_to(1.0 / peak, Q.shape).copy()


def term_errors(Q: np.ndarray, Qfit: np.ndarray) -> np.ndarray:
    """Per term error ``max_k |Q~_ij - Q_ij| / max_k |Q_ij|`` (n, n + nc); terms that vanish get
    the error relative to the largest term."""
    peak = np.max(np.abs(Q), axis=0)
    peak = np.where(peak > 1e-12 * np.max(peak), peak, np.max(peak))
    return np.max(np.abs(Qfit - Q), axis=0) / peak


def source_hash(k: np.ndarray, Q: np.ndarray, n: int, settings: dict, weights: np.ndarray | None) -> str:
    """Hash of everything a fit depends on, to detect a stored fit that no longer matches its case."""
    h = hashlib.sha256()
    for arr in (np.ascontiguousarray(k, float), np.ascontiguousarray(Q, complex)):
        h.update(arr.tobytes())
        h.update(str(arr.shape).encode())
    h.update(str(n).encode())
    h.update(repr(sorted(settings.items())).encode())
    if weights is not None:
        h.update(np.ascontiguousarray(weights, float).tobytes())
    return h.hexdigest()


def _lstsq_eq(A: np.ndarray, b: np.ndarray, C: np.ndarray | None, d: np.ndarray | None, soft: int = 0) -> np.ndarray:
    """Minimise ``|A u - b|`` subject to ``C u = d`` (null-space method).

    The first ``soft`` rows of C are exact points that leave no freedom when taken as equalities
    (as many rows as unknowns or more): they are then weighted least-squares rows instead, so the
    remaining constraints (k = 0 slopes) stay exact and the data still count."""
    if C is None or C.shape[0] == 0:
        return sla.lstsq(A, b, lapack_driver="gelsy")[0]
    if soft and np.linalg.matrix_rank(C) >= A.shape[1]:
        scale = (
            30.0 * max(np.linalg.norm(A, axis=1).max(), 1e-300) / max(np.linalg.norm(C[:soft], axis=1).max(), 1e-300)
        )
        A = np.vstack([A, scale * C[:soft]])
        b = np.concatenate([b, scale * d[:soft]])
        C, d = C[soft:], d[soft:]
        if C.shape[0] == 0:
            return sla.lstsq(A, b, lapack_driver="gelsy")[0]
    up = sla.lstsq(C, d, lapack_driver="gelsy")[0]
    N = sla.null_space(C)
    if N.shape[1] == 0:
        return up
    z = sla.lstsq(A @ N, b - A @ up, lapack_driver="gelsy")[0]
    return up + N @ z


# Rows of the data from which the minimum-state steps use the arrow-structured solve: every size since its reduced
# problem is solved on each row's triangle (one six-mode, 7-lag candidate fit of the AFW-like wing 0.36 -> 0.07 s,
# a ten-mode BAH fit 0.9 -> 0.11 s, two-mode sections the same; the fits the same to 1e-11). Tests raise it to
# force the full constrained solve, the reference.
ARROW_ROWS = 1


def _arrow_lstsq(
    s: np.ndarray,
    Lf: np.ndarray,
    lag: np.ndarray,
    W: np.ndarray,
    B: np.ndarray,
    fixed: np.ndarray,
    slope: np.ndarray,
    lags: np.ndarray,
    cache: dict | None = None,
):
    """Every column of the minimum-state E-step (or D-step) at once, by the structure of its least squares.

    Column j: minimise ``sum_{l,a} |W_laj (s_l A1_aj + s_l^2 A2_aj + Lf_a . (lag_l * E_j) - B_laj)|^2`` over
    ``A1[:, j], A2[:, j]`` and ``E[:, j]`` (L,), where the rows ``fixed[:, j]`` match the slope at k = 0 exactly,
    ``A1_aj + (Lf_a / lags) . E_j = slope_aj`` (A1 eliminated there). The local unknowns of row a meet only that
    row's equations (an arrow-shaped system): a Householder QR of each row's local columns splits its equations
    into as many that hold them and the rest, which hold ``E_j`` alone; the stacked rest is one small problem in
    ``E_j`` (L columns instead of 2 r + L), solved for every column by one batched QR, then each row's local
    unknowns follow from its triangle. Row a's rest is its stored lag columns times ``Lf_a`` column by column, so
    the triangle of their QR (L rows, kept) times ``Lf_a`` is the same problem up to a constant residual: the
    batched QR has ``r L`` rows per column instead of ``r (2 nk - 1)`` (rows padded with zero rows where a row has
    fewer, which change no least-squares solution). The same minimiser as the full constrained problem (1e-12
    relative on the AFW-like structure case). Returns ``(A1, A2, E)`` of shapes (r, c), (r, c), (L, c), or None
    where a row's unknowns are not determined (then the caller solves each column in full). ``cache``: a dict kept
    by the caller across the iterations of one step (the same ``s``, ``W``, ``B``, ``fixed`` and ``slope`` every
    time, only ``Lf`` changes): the local QRs and the triangles of the rest do not depend on ``Lf`` and are
    computed once (:func:`_arrow_local`); each iteration scales the stored triangles by ``Lf`` and solves the
    reduced problem."""
    _, r, c = W.shape
    L = lag.shape[1]
    fx = np.asarray(fixed, bool).T  # (c, r)
    cache = {} if cache is None else cache
    if "rows" not in cache:
        cache["rows"] = _arrow_local(s, lag, W, B, fx, slope, lags)
    if cache["rows"] is None:
        return None
    g = Lf / lags[None, :]  # (r, L): d/ds at s = 0 of the lag terms
    red_a = np.zeros((c, r, L, L))
    red_b = np.zeros((c, r, L))
    backs = []
    for mask, rows, local, R, head, tail_r, tail_b, head_b in cache["rows"]:
        # Row a's shared columns are its stored lag columns times Lf_a (Lf is real): the triangle of its equations
        # beyond the local unknowns' scales the same way, so row a brings L rows to the reduced problem.
        scale = Lf[rows][:, None, :]
        red_a[mask, : tail_r.shape[1]] = tail_r * scale
        red_b[mask, : tail_b.shape[1]] = tail_b
        backs.append((mask, local, R, head * scale, head_b))
    Qe, Re = np.linalg.qr(red_a.reshape(c, -1, L))
    de = np.abs(np.diagonal(Re, axis1=1, axis2=2))
    if not np.all(de > 1e-12 * np.maximum(de.max(axis=1, keepdims=True), 1e-300)):
        return None
    E = np.linalg.solve(Re, (np.swapaxes(Qe, 1, 2) @ red_b.reshape(c, -1)[:, :, None]))[:, :, 0]  # (c, L)
    A = np.zeros((c, r, 2))
    for mask, local, Rm, shm, rm in backs:
        e = np.broadcast_to(E[:, None, :], (c, r, L))[mask]
        sub = A[mask]
        sub[:, local] = np.linalg.solve(Rm, (rm - (shm @ e[:, :, None])[:, :, 0])[:, :, None])[:, :, 0]
        A[mask] = sub
    if fx.any():
        A[..., 0] = np.where(fx, np.asarray(slope, float).T - E @ g.T, A[..., 0])
    return A[..., 0].T, A[..., 1].T, E.T


def _arrow_local(s, lag, W, B, fx, slope, lags):
    """The parts of :func:`_arrow_lstsq` that do not change over the iterations of one step: for the free rows
    (local unknowns A1, A2) and the fixed rows (A2 alone), the Householder QR of each row's local columns and, of
    the reflected lag columns ``Q^T W lag`` (nm, 2 nk, L; on a fixed row with its eliminated A1 column, which is
    ``-s / lags`` times the same ``Lf_a``, folded in), the rows that meet the local unknowns (``head``) and the
    triangle of the rest (``tail_r``, from a second QR, with its right-hand side ``tail_b``): the rest's
    least-squares problem in ``E_j`` is that triangle's, times ``Lf_a`` column by column, up to a constant
    residual. None where a row's local unknowns are not determined."""
    ww = np.concatenate([W, W]).transpose(2, 1, 0)  # (c, r, 2 nk)
    cols = np.stack([np.concatenate([s.real, s.imag]), np.concatenate([(s * s).real, (s * s).imag])], axis=1)
    lagri = np.concatenate([lag.real, lag.imag])  # (2 nk, L)
    rhs = np.concatenate([B.real, B.imag]).transpose(2, 1, 0) * ww  # (c, r, 2 nk)
    s1 = cols[:, 0][None, None, :] * ww  # (c, r, 2 nk): the A1 column
    if fx.any():  # A1 = slope - g . e on the fixed rows: its column moves into the shared and right-hand sides
        rhs -= fx[..., None] * s1 * np.asarray(slope, float).T[..., None]
    parts = []
    for mask, local in ((~fx, [0, 1]), (fx, [1])):
        if not mask.any():
            continue
        m = len(local)
        q, R = np.linalg.qr(ww[mask][:, :, None] * cols[None, :, local], mode="complete")
        d = np.abs(np.diagonal(R[:, :m, :m], axis1=1, axis2=2))
        if not np.all(d > 1e-12 * max(float(d.max()), 1e-300)):
            return None
        qt = np.swapaxes(q, 1, 2)
        P = qt @ (ww[mask][:, :, None] * lagri[None])
        if m == 1:  # the eliminated A1 column: -s (Lf_a / lags) per lag, the same Lf_a scaling as the lag columns
            P -= (qt @ s1[mask][:, :, None]) / lags[None, None, :]
        rq = (qt @ rhs[mask][:, :, None])[:, :, 0]
        q2, tail_r = np.linalg.qr(P[:, m:, :])
        tail_b = (np.swapaxes(q2, 1, 2) @ rq[:, m:, None])[:, :, 0]
        parts.append((mask, np.nonzero(mask)[1], local, R[:, :m, :m], P[:, :m, :], tail_r, tail_b, rq[:, :m]))
    return parts


def _ri(M: np.ndarray) -> np.ndarray:
    """Stack real and imaginary parts along the first axis (complex equations -> real ones)."""
    return np.concatenate([M.real, M.imag], axis=0)


def tabulated_slope(k: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``dQ/ds_bar`` at k = 0 from the table: ``Im Q`` is odd in k, so the slope is ``Im Q(k1) / k1``
    corrected by the next point (``Im Q = a k + c k^3``: exact for the first two odd terms)."""
    k1, k2 = k[1], k[2]
    i1, i2 = Q[1].imag / k1, Q[2].imag / k2
    return (i1 * k2**2 - i2 * k1**2) / (k2**2 - k1**2)


def fit_roger(
    k: np.ndarray,
    Q: np.ndarray,
    n: int,
    lags: np.ndarray,
    weights: np.ndarray | None = None,
    exact_k: np.ndarray | None = None,
    Q_exact: np.ndarray | None = None,
    slope: np.ndarray | None = None,
    slope_columns: np.ndarray | None = None,
) -> RFA:
    """Roger's approximation ``A0 + A1 s + A2 s^2 + sum_l A_{l+2} s / (s + gamma_l)`` (Eq. 2 form).

    Each term is fitted independently by weighted least squares, exact at k = 0 (and at
    ``exact_k``, with the complex values ``Q_exact`` there); with ``slope`` (n, m) and a column mask
    ``slope_columns``, those columns also match the slope ``dQ/ds_bar`` at k = 0 exactly.
    """
    k = np.asarray(k, float)
    lags = np.asarray(lags, float)
    nk, nr, m = Q.shape
    W = np.ones(Q.shape) if weights is None else weights
    A0 = Q[0].real.copy()
    s = 1j * k
    basis = np.column_stack([s, s * s] + [s / (s + g) for g in lags])  # (nk, 2 + L)
    ex = np.zeros(0) if exact_k is None else np.asarray(exact_k, float)
    sc = 1j * ex
    cbasis = np.column_stack([sc, sc * sc] + [sc / (sc + g) for g in lags]) if ex.size else None
    sbasis = np.r_[1.0, 0.0, 1.0 / lags][None, :]
    L = lags.size
    coef = np.zeros((2 + L, nr, m))
    for i in range(nr):
        for j in range(m):
            w = W[:, i, j]
            A = _ri(w[:, None] * basis)
            b = _ri(w * (Q[:, i, j] - A0[i, j]))
            C = np.zeros((0, 2 + L))
            d = np.zeros(0)
            if cbasis is not None:
                C, d = _ri(cbasis), _ri(Q_exact[:, i, j] - A0[i, j])
            soft = C.shape[0]
            if slope is not None and slope_columns is not None and slope_columns[j]:
                C, d = np.vstack([C, sbasis]), np.r_[d, slope[i, j]]
            coef[:, i, j] = _lstsq_eq(A, b, C, d, soft=soft)
    D = np.tile(np.eye(nr), (1, L))
    E = coef[2:].reshape(L * nr, m)
    R = -np.repeat(lags, nr)
    rfa = RFA("roger", lags, A0, coef[0], coef[1], D, E, R, n, exact_k=ex)
    rfa.error = term_errors(Q, rfa.evaluate(k))
    rfa.history = np.array([weighted_error(Q, rfa.evaluate(k), W)])
    return rfa


def weighted_error(Q: np.ndarray, Qfit: np.ndarray, W: np.ndarray) -> float:
    """Total weighted squared error ``sum W^2 |Q~ - Q|^2`` minimised by the fits."""
    return float(np.sum((W * np.abs(Qfit - Q)) ** 2))


def fit_minimum_state(
    k: np.ndarray,
    Q: np.ndarray,
    n: int,
    lags: np.ndarray,
    weights: np.ndarray | None = None,
    exact_k: np.ndarray | None = None,
    Q_exact: np.ndarray | None = None,
    max_iter: int = 200,
    tol: float = 1e-9,
    D0: np.ndarray | None = None,
    slope: np.ndarray | None = None,
    slope_columns: np.ndarray | None = None,
) -> RFA:
    """Karpel's minimum-state approximation (Eq. 2) by alternating weighted least squares.

    Parameters
    ----------
    k, Q : tabulated reduced frequencies (k[0] = 0) and ``Q(ik)`` of shape (nk, n, n + nc).
    n : number of structural modes (rows of Q).
    lags : the lag roots ``-R`` (positive, distinct); one aerodynamic state each.
    weights : (nk, n, n + nc) weights; default uniform (callers pass normalised weights).
    exact_k, Q_exact : extra reduced frequencies where the fit is exact, and Q there.
    max_iter, tol : stop after ``max_iter`` iterations or when an iteration lowers the weighted
        error by less than ``tol`` relative.
    D0 : starting D (n, nL); by default the dominant singular vectors of Roger's lag matrices.
    slope, slope_columns : ``dQ/ds_bar`` at k = 0 (n, n + nc) and the columns that must match it
        exactly (Karpel's constrained fit: the aerodynamic damping of rigid-body modes,
        ``A1 + D (-R)^-1 E = dQ/ds_bar(0)``).

    Returns
    -------
    RFA with ``history`` the weighted error after every iteration, and the fit of the lowest error.
    """
    k = np.asarray(k, float)
    lags = np.asarray(lags, float)
    nk, nr, m = Q.shape
    L = lags.size
    W = np.ones(Q.shape) if weights is None else weights
    ex = np.zeros(0) if exact_k is None else np.asarray(exact_k, float)
    A0 = Q[0].real.copy()
    s = 1j * k
    lagf = s[:, None] / (s[:, None] + lags[None, :])  # (nk, L)
    dQ = Q - A0[None]
    sc = 1j * ex
    lagc = sc[:, None] / (sc[:, None] + lags[None, :])
    dQc = (Q_exact - A0[None]) if ex.size else None
    smask = np.zeros((nr, m), bool)
    if slope is not None and slope_columns is not None:
        smask[:, np.asarray(slope_columns, bool)] = True
    slope_t = np.zeros((nr, m)) if slope is None else np.asarray(slope, float)

    if D0 is None:
        roger = fit_roger(k, Q, n, lags, W, ex if ex.size else None, Q_exact, slope, slope_columns)
        D = np.zeros((nr, L))
        for r in range(L):
            Lr = roger.E[r * nr : (r + 1) * nr]
            u, sv, _ = np.linalg.svd(Lr)
            D[:, r] = u[:, 0] * np.sqrt(sv[0]) if sv[0] > 0 else 1.0
    else:
        D = np.array(D0, float)

    def right_factor(Lf, lag, lagc_, dQ_, dQc_, W_, sl_, sm_, cache):
        """With the left factor ``Lf`` (r, L) fixed, solve each column j of the data for
        ``A1[:, j], A2[:, j]`` and the right factor's column (the E-step; on transposed data,
        where D and E swap roles, it is the D-step). ``sm_[a, j]``: entry (a, j) matches the slope
        ``sl_[a, j]`` at k = 0; ``cache`` the step's factorisations that do not change with ``Lf``."""
        r, c = dQ_.shape[1], dQ_.shape[2]
        A1 = np.zeros((r, c))
        A2 = np.zeros((r, c))
        Rf = np.zeros((L, c))
        eye = np.eye(r)

        def basis(ss, lg):
            return np.concatenate(
                [
                    np.einsum("l,ia->lia", ss, eye),
                    np.einsum("l,ia->lia", ss * ss, eye),
                    np.einsum("ir,lr->lir", Lf, lg),
                ],
                axis=2,
            ).reshape(-1, 2 * r + L)

        # Only slope rows as equalities: the arrow-structured solve (ARROW_ROWS); exact points take the full one.
        if not ex.size and r >= ARROW_ROWS:
            fast = _arrow_lstsq(s, Lf, lag, W_, dQ_, sm_, sl_, lags, cache)
            if fast is not None:
                return fast
        base = basis(s, lag)
        cbase = basis(sc, lagc_) if ex.size else None
        sbase = np.hstack([eye, np.zeros((r, r)), Lf / lags[None, :]])  # d/ds at s = 0
        for j in range(c):
            w = W_[:, :, j].reshape(-1)
            A = _ri(w[:, None] * base)
            b = _ri(w * dQ_[:, :, j].reshape(-1))
            C = np.zeros((0, 2 * r + L))
            d = np.zeros(0)
            if cbase is not None:
                C, d = _ri(cbase), _ri(dQc_[:, :, j].reshape(-1))
            soft = C.shape[0]
            rows = np.flatnonzero(sm_[:, j])
            if rows.size:
                C, d = np.vstack([C, sbase[rows]]), np.r_[d, sl_[rows, j]]
            u = _lstsq_eq(A, b, C, d, soft=soft)
            A1[:, j], A2[:, j], Rf[:, j] = u[:r], u[r : 2 * r], u[2 * r :]
        return A1, A2, Rf

    e_cache: dict = {}  # the E-step's and the D-step's factorisations that stay the same over the iterations
    d_cache: dict = {}

    def e_step(D):
        return right_factor(D, lagf, lagc, dQ, dQc, W, slope_t, smask, e_cache)

    def d_step(E):
        T = (0, 2, 1)
        A1t, A2t, Dt = right_factor(
            E.T,
            lagf,
            lagc,
            dQ.transpose(T),
            None if dQc is None else dQc.transpose(T),
            W.transpose(T),
            slope_t.T,
            smask.T,
            d_cache,
        )
        return A1t.T, A2t.T, Dt.T

    def current(A1, A2, D, E):
        return RFA("minimum-state", lags, A0, A1, A2, D, E, -lags.copy(), n, exact_k=ex)

    history = []
    A1, A2, E = e_step(D)
    history.append(weighted_error(Q, current(A1, A2, D, E).evaluate(k), W))
    best = (history[-1], (A1, A2, D, E))
    for _ in range(max_iter):
        A1, A2, D = d_step(E)
        # Balance D and E (the product is unchanged) so neither drifts to huge or tiny values.
        scale = np.maximum(np.max(np.abs(D), axis=0), 1e-300)
        D = D / scale
        A1, A2, E = e_step(D)
        history.append(weighted_error(Q, current(A1, A2, D, E).evaluate(k), W))
        if history[-1] < best[0]:
            best = (history[-1], (A1, A2, D, E))
        prev, now = history[-2], history[-1]
        if abs(prev - now) <= tol * max(prev, 1e-300):
            break
    rfa = current(*best[1])
    rfa.iterations = len(history) - 1
    rfa.history = np.array(history)
    rfa.error = term_errors(Q, rfa.evaluate(k))
    return rfa
