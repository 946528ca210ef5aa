"""Large models: sweep a reduced pencil, refine every crossing on the full one.

A dense eigen-solution of the full closed loop at every sweep point costs O(N^3) and dominates
above a few hundred states. Flutter and the margins only concern the few roots near the imaginary
axis: the low structural modes, the aerodynamic lags and the actuators. Here

1. those roots are found at a few dynamic pressures and gain settings by shift-invert Arnoldi
   (ARPACK ``eigs`` on ``(F - sigma E)^-1 E``, one real LU per sample); the displacement parts of
   their right eigenvectors span a real structural Ritz basis ``Phi`` (n x m, m << n);
2. the ASE model is rebuilt in that basis (``Ms -> Phi^T Ms Phi``, the RFA's structural rows and
   columns, sensor rows; lags and actuators whole: Eq. 24-26 with a Ritz basis), which keeps the
   second-order structure (no spurious roots, as a plain Galerkin projection of the first-order
   pencil gives), and swept with the dense machinery of :mod:`omase.stability.eigen` at O(m^3);
3. each crossing the reduced sweep brackets is refined on the full pencil: Newton in ``t`` on
   ``Re lambda = 0`` with the eigenpair from two-sided inverse iteration (one complex LU per
   Newton step, two-sided Rayleigh quotient), so q_f, the margins and their derivatives (from the
   full left and right eigenvectors, Eq. 15) are those of the full model.

A root that the basis does not capture (far from every sample's window) is not followed: the
window ``k`` must cover the frequencies where flutter can occur. The dense path stays the default
for small models and is the check of this one (tests compare both).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.linalg as sla
from scipy.sparse.linalg import LinearOperator, eigs

from ..errors import ConvergenceError
from ..statespace import ASEModel, Pencil
from ..statespace import real_mv as _mv
from ..statespace import real_vm as _vm
from .eigen import EIG_COUNT, Crossing, find_crossings, on_blas_threads, sweep
from .flutter import DEFAULT_N_Q, FlutterResult, QFamily, classify, q_grid, rigid_branches
from .margins import GainFamily, MarginsResult, margins


def nearest_roots(
    F: np.ndarray, E: np.ndarray, sigma: float, k: int, pencil: Pencil | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` eigenvalues of ``F x = lambda E x`` nearest ``sigma`` (real) and their right vectors.

    With the ``pencil`` whose closed loop ``(F, E)`` is, the shift-invert solves go through its kinematic rows
    (:class:`KinematicLU`: one LU of size N - n instead of N, about 8 x cheaper when the structure dominates N)."""
    N = F.shape[0]
    if k >= N - 1:
        lam, X = sla.eig(F, E)
        idx = np.argsort(np.abs(lam - sigma))[:k]
        return lam[idx], X[:, idx]
    if pencil is not None:
        klu = KinematicLU(pencil, F, E, sigma)
        op = LinearOperator((N, N), matvec=lambda v: klu.solve(E @ v), dtype=F.dtype)
    else:
        lu = sla.lu_factor(F - sigma * E, check_finite=False)
        op = LinearOperator((N, N), matvec=lambda v: sla.lu_solve(lu, E @ v, check_finite=False), dtype=F.dtype)
    nu, X = eigs(op, k=k, which="LM", ncv=min(N, 2 * k + 1), tol=1e-12)
    EIG_COUNT.n += 1
    return sigma + 1.0 / nu, X


def ritz_modes(pencil: Pencil, samples: list[tuple[float, np.ndarray]], k: int, sigma: float) -> np.ndarray:
    """Real orthonormal structural basis ``Phi`` (n, m): the displacement parts of the right
    eigenvectors of the ``k`` roots nearest ``sigma`` at each ``(q, G)`` sample (real and imaginary
    parts), completed by nothing else: the aerodynamic lag and actuator states are kept whole."""
    cols = []
    for q, G in samples:
        _, X = nearest_roots(*pencil.closed(q, G), sigma, k, pencil)
        Xs = X[pencil.xi]
        cols += [Xs.real, Xs.imag]
    U, s, _ = np.linalg.svd(np.hstack(cols), full_matrices=False)
    return U[:, s > 1e-8 * s[0]]


def reduced_model(model: ASEModel, Phi: np.ndarray) -> ASEModel:
    """The ASE model in the structural basis ``xi = Phi eta`` (Eq. 24-26 with a Ritz basis): Ms, Ks,
    Bs, Mc, the RFA's structural rows and columns and the sensor rows projected; lags, control modes
    and actuators unchanged. Second-order structure and symmetry are kept, so no spurious roots."""
    r, n = model.rfa, model.n

    def aero(A):
        return np.hstack([Phi.T @ A[:, :n] @ Phi, Phi.T @ A[:, n:]])

    rfa = replace(
        r,
        A0=aero(r.A0),
        A1=aero(r.A1),
        A2=aero(r.A2),
        D=Phi.T @ r.D,
        E=np.hstack([r.E[:, :n] @ Phi, r.E[:, n:]]),
        n=Phi.shape[1],
    )
    sensors = [replace(s, modal=np.asarray(s.modal) @ Phi) for s in model.sensors]
    return replace(
        model,
        Ms=Phi.T @ model.Ms @ Phi,
        Ks=Phi.T @ model.Ks @ Phi,
        Bs=Phi.T @ model.Bs @ Phi,
        Mc=Phi.T @ model.Mc,
        rfa=rfa,
        sensors=sensors,
        modes=None,
        design=None,
        gaf=None,  # the reduced model is internal: the full model is the one verified
    )


def lift(pencil: Pencil, reduced: Pencil, Phi: np.ndarray, z: np.ndarray) -> np.ndarray:
    """A reduced state vector as a full one: structural parts through Phi, the others as they are."""
    x = np.zeros(pencil.E0.shape[0], dtype=z.dtype)
    x[pencil.xi] = Phi @ z[reduced.xi]
    x[pencil.xd] = Phi @ z[reduced.xd]
    x[pencil.xa] = z[reduced.xa]
    x[pencil.xac] = z[reduced.xac]
    x[pencil.xl] = z[reduced.xl]  # the control law's filter states
    return x


class KinematicLU:
    """LU of ``A = F - lam E`` through the kinematic rows ``xi_dot = v`` of the pencil (rows ``xi``:
    ``E = I`` on ``xi``, ``F = I`` on ``xd``, nothing else): ``x_xd = r_xi + lam x_xi`` eliminates the
    velocities, leaving ``S = [A_r,xi + lam A_r,xd | A_r,o]`` of size N - n, whose one LU solves both
    ``A x = r`` and ``A^H y = r`` (8 x cheaper than the full LU when the structure dominates N)."""

    def __init__(self, pencil: Pencil, F: np.ndarray, E: np.ndarray, lam: complex):
        N = F.shape[0]
        n = pencil.xi.stop - pencil.xi.start
        if (pencil.xi.start, pencil.xd.start, pencil.xd.stop) == (0, n, 2 * n):
            # The assembled layout (displacements, velocities, the rest): slices, so the rows and columns below are
            # views, not copies (at 2000 states each copy of those rows is 32 MB).
            self.xi, self.xd, self.rest, self.o = pencil.xi, pencil.xd, slice(n, N), slice(2 * n, N)
        else:
            self.xi = np.arange(N)[pencil.xi]
            self.xd = np.arange(N)[pencil.xd]
            self.rest = np.setdiff1d(np.arange(N), self.xi)  # rows other than the kinematic ones
            self.o = np.setdiff1d(self.rest, self.xd)  # states other than displacements and velocities
        self.lam, self.N = lam, N
        A = F[self.rest] - lam * E[self.rest]
        self.A_xd = A[:, self.xd]
        S = np.hstack([A[:, self.xi] + lam * self.A_xd, A[:, self.o]])
        self.lu = sla.lu_factor(S, check_finite=False)
        self.n = n

    def solve(self, r: np.ndarray) -> np.ndarray:
        n = self.n
        z = sla.lu_solve(self.lu, r[self.rest] - _mv(self.A_xd, r[self.xi]), check_finite=False)
        x = np.zeros(self.N, dtype=z.dtype)
        x[self.xi], x[self.o] = z[:n], z[n:]
        x[self.xd] = r[self.xi] + self.lam * x[self.xi]
        return x

    def solve_h(self, r: np.ndarray) -> np.ndarray:
        rhs = np.concatenate([r[self.xi] + np.conj(self.lam) * r[self.xd], r[self.o]])
        y_r = sla.lu_solve(self.lu, rhs, trans=2, check_finite=False)
        y = np.zeros(self.N, dtype=y_r.dtype)
        y[self.rest] = y_r
        y[self.xi] = r[self.xd] - (y_r.conj() @ self.A_xd).conj()  # A_xd^H y_r without a conjugate copy of A_xd
        return y


def refine_full(family, t: float, lam: complex, x: np.ndarray, step_tol: float = 1e-8, max_iter: int = 6) -> Crossing:
    """Newton on ``Re lambda(t) = 0`` for the full family's root near ``lam`` (start vector ``x``).

    Newton converges quadratically from the reduced model's crossing: after a step below ``step_tol``
    (relative) the crossing is exact to round-off, and the eigenvectors, taken at the last iterate,
    are within ``step_tol`` of the crossing's (so are the derivatives). One complex LU per step is the
    cost that matters for large N; two or three steps are usual. A gain or phase family (:class:`GainFamily`) needs
    only the first: :func:`_refine_on_one_lu`."""
    if isinstance(family, GainFamily):
        c = _refine_on_one_lu(family, t, lam, x, step_tol, max_iter)
        if c is not None:
            return c
    n0 = EIG_COUNT.n
    y = x.copy()
    for _ in range(max_iter):
        F, E = family.matrices(t)
        lu = KinematicLU(family.pencil, F, E, lam)
        EIG_COUNT.n += 1
        for _ in range(2):  # two-sided inverse iteration from the predicted root
            x = lu.solve(_mv(E, x))
            x /= np.linalg.norm(x)
            y = lu.solve_h(_vm(y.conj(), E).conj())  # E^H y without forming E^H
            y /= np.linalg.norm(y)
        t, lam, c = _newton_step(family, t, x, y, _mv(E, x), _mv(F, x), step_tol, n0)
        if c is not None:
            return c
    raise RuntimeError(f"full-model refinement did not converge near t = {t:.6g} (lambda = {lam:.6g})")


INVERSE_STEPS = 2  # inverse iterations per Newton step at the fixed shift of _refine_on_one_lu


def _refine_on_one_lu(
    family: GainFamily, t: float, lam: complex, x: np.ndarray, step_tol: float, max_iter: int
) -> Crossing | None:
    """:func:`refine_full` of a gain or phase family on one LU: ``F(t) - sigma E(t) = A_0 + dg(t) B_i w^T`` with
    ``A_0`` the pencil at the first iterate, ``dg = G_ij(t) - G_ij(t_0)`` and ``w = Cv_j + sigma Ca_j`` (the loop's
    gain enters F and E through one actuator column and one sensor row), so every Newton step solves with ``A_0``'s
    LU and a Sherman-Morrison correction, by inverse iteration at the fixed shift ``sigma`` (the reduced model's root:
    the step's root stays far nearer it than any other). None when Newton does not settle in ``max_iter`` steps
    (the caller then refactors at every step)."""
    n0 = EIG_COUNT.n
    F0, E0 = family.matrices(t)
    sigma, g0 = lam, family.Gn * family.factor(t)
    lu = KinematicLU(family.pencil, F0, E0, sigma)
    EIG_COUNT.n += 1
    u, cv, ca = family.Bi, family.Cvj, family.Caj
    w = cv + sigma * ca
    z = lu.solve(u.astype(complex))  # A_0^-1 B_i
    z_h = lu.solve_h(np.conj(w))  # A_0^-H conj(w)
    wz, uz_h = w @ z, u @ z_h

    def e_x(v: np.ndarray, dg: complex) -> np.ndarray:  # E(t) v, with dg = G_ij(t) - G_ij(t_0)
        return _mv(E0, v) - dg * u * (ca @ v)

    y = x.copy()
    for _ in range(max_iter):
        dg = family.Gn * family.factor(t) - g0
        for _ in range(INVERSE_STEPS):
            a = lu.solve(e_x(x, dg))
            x = a - z * (dg * (w @ a) / (1.0 + dg * wz))
            x /= np.linalg.norm(x)
            a = lu.solve_h(_vm(y.conj(), E0).conj() - np.conj(dg) * ca * (u @ y))
            y = a - z_h * (np.conj(dg) * (u @ a) / (1.0 + np.conj(dg) * uz_h))
            y /= np.linalg.norm(y)
        t, lam, c = _newton_step(family, t, x, y, e_x(x, dg), _mv(F0, x) + dg * u * (cv @ x), step_tol, n0)
        if c is not None:
            return c
    return None


def _newton_step(family, t, x, y, Ex, Fx, step_tol, n0) -> tuple[float, complex, Crossing | None]:
    """One Newton step on ``Re lambda(t) = 0`` from the vectors ``x``, ``y`` and the products ``E x``, ``F x`` at
    ``t`` (Eq. 16): ``(t, lambda)`` of the next iterate, and the crossing when the step was below ``step_tol``."""
    yc = y.conj()
    den = yc @ Ex
    lam = complex((yc @ Fx) / den)
    yFx, yEx = _derivative_forms(family, t, yc, x)
    dl = complex((yFx - lam * yEx) / den)
    dt = -lam.real / dl.real
    t_new, lam = t + dt, lam + dl * dt
    if abs(dt) <= step_tol * max(abs(t), 1.0):
        return t_new, lam, Crossing(t_new, lam, x, y, dl, "unstable", -1, EIG_COUNT.n - n0)
    return t_new, lam, None


def _derivative_forms(family, t: float, yc: np.ndarray, x: np.ndarray) -> tuple[complex, complex]:
    """``(y^H dF/dt x, y^H dE/dt x)``: from the family's rank-one form when it has one (a gain or phase family:
    ``dF = dg B_i Cv_j``, so two inner products instead of an N x N outer product), else from its matrices."""
    forms = getattr(family, "derivative_forms", None)
    if forms is not None:
        return forms(t, yc, x)
    dF, dE = family.dmatrices(t)
    return yc @ _mv(dF, x), yc @ _mv(dE, x)


def _refined(c: Crossing, family, x0: np.ndarray) -> Crossing:
    """A reduced crossing refined on the full family (the reduced sweep's direction and branch).

    Where the refinement cannot converge (a real root crossing at the origin beside a neutral rigid-body
    root: inverse iteration cannot separate them) the reduced crossing is kept, lifted, with
    ``refined = False``; callers refuse to report such a crossing as q_f or a margin."""
    try:
        full = refine_full(family, c.t, c.lam, x0)
    except RuntimeError:
        return replace(c, x=x0, y=x0, refined=False)
    full.direction, full.branch = c.direction, c.branch
    if family.real and full.lam.imag < 0:  # keep the upper half-plane root of a real family
        full.lam, full.x, full.y, full.dlam = np.conj(full.lam), full.x.conj(), full.y.conj(), np.conj(full.dlam)
    return full


def default_samples(model: ASEModel, q_max: float, G: np.ndarray, q_design: float | None) -> list:
    """Closed loop at the start, middle and end of the q range, and the loop at 10x gain at q_d (where
    the gain margins are found; the phase sweeps stay near the nominal loop's roots)."""
    qs = q_max * np.array([1e-3, 0.5, 1.0])  # the Ritz samples (the sweep itself starts lower, at q_grid)
    out = [(q, G) for q in qs]
    if q_design is not None and G.any():
        out += [(q_design, 10.0 * G)]
    return out


@on_blas_threads
def flutter_reduced(
    model: ASEModel,
    q_max: float,
    G: np.ndarray | None = None,
    Phi: np.ndarray | None = None,
    k: int = 24,
    sigma: float | None = None,
    n_q: int = DEFAULT_N_Q,
    q_design: float | None = None,
) -> FlutterResult:
    """:func:`omase.stability.flutter.flutter` for large models (reduced sweep, full refinement).

    ``Phi`` defaults to :func:`ritz_modes` of the ``k`` roots nearest ``sigma`` (default: a small
    negative shift, so a neutral root at the origin does not make the shifted matrix singular) at
    :func:`default_samples`. ``result.sweep`` is the reduced sweep, ``result.basis`` is ``Phi``;
    crossings and ``critical`` are full-model roots with full left and right eigenvectors.
    """
    pencil = model.pencil()
    G = np.asarray(model.G if G is None else G, float)
    if Phi is None:
        Phi = ritz_modes(pencil, default_samples(model, q_max, G, q_design), k, _shift(model, sigma))
    red = reduced_model(model, Phi).pencil()
    fam_r, fam = QFamily(red, G), QFamily(pencil, G)
    sw = sweep(fam_r, q_grid(q_max, n_q))
    n0 = EIG_COUNT.n
    rigid = rigid_branches(sw, red)  # flight-mechanics crossings are listed, not flutter: not refined
    crossings = [
        _refined(c, fam, lift(pencil, red, Phi, c.x))
        if c.branch not in rigid
        else replace(c, x=lift(pencil, red, Phi, c.x), y=lift(pencil, red, Phi, c.y), refined=False)
        for c in find_crossings(fam_r, sw)
    ]
    res = FlutterResult(q_max=q_max, V=model.V, b=model.b, crossings=crossings, sweep=sw, pencil=pencil, G=G)
    res.eig_refine = EIG_COUNT.n - n0
    res.basis = Phi
    classify(res, sw, red, crossings, lambda c: c.t)
    if res.critical is not None and not res.critical.refined:
        raise ConvergenceError(
            f"flutter crossing near q = {res.critical.t:.6g}: the full-model Newton refinement "
            "did not converge (use the dense path, omase.stability.flutter.flutter)"
        )
    return res


@on_blas_threads
def margins_reduced(
    model: ASEModel, q_design: float, G: np.ndarray, Phi: np.ndarray, loops: list[tuple[int, int]] | None = None
) -> MarginsResult:
    """:func:`omase.stability.margins.margins` for large models: the gain and phase sweeps on the
    reduced model, each first destabilising crossing refined on the full one. The nominal stability
    check is the reduced model's (roots outside the basis are the well-damped high-frequency ones)."""
    pencil = model.pencil()
    red = reduced_model(model, Phi).pencil()

    def refine(c: Crossing, fam: GainFamily) -> Crossing:
        full = _refined(c, fam, lift(pencil, red, Phi, c.x))
        if not full.refined:
            raise ConvergenceError(
                f"margin of loop ({fam.i}, {fam.j}) ({fam.kind}) near t = {c.t:.6g}: the full-model refinement "
                "did not converge (use the dense path, omase.stability.margins.margins)"
            )
        return full

    return margins(model, q_design, G=G, pencil=pencil, loops=loops, search=red, refine=refine)


def _shift(model: ASEModel, sigma: float | None) -> float:
    if sigma is not None:
        return float(sigma)
    w2 = np.abs(np.diag(model.Ks) / np.diag(model.Ms))
    w_ref = np.sqrt(w2[w2 > 0].min()) if np.any(w2 > 0) else 1.0
    return -1e-3 * w_ref
