"""The ASE state-space model (Eq. 4-9) as a pencil linear in q and G, and its derivatives (Eq. 15-30).

State ``x = {xi, xi_dot, x_a, x_ac}`` (Eq. 5a, 7) with ``x_ac,i = (delta_i, delta_i', delta_i'')``.
The open loop is ``E(q) x_dot = F(q) x + B u``, ``E = E0 + q E1``, ``F = F0 + q F1``; only the
``xi_ddot`` row block depends on q (it holds ``M_bar_s = Ms + q b^2/V^2 As2``, Eq. 5). Rate
sensors read ``y = Cv x``, acceleration sensors ``y = Ca x_dot`` (Eq. 8). Closing ``u = G y``
(Eq. 9, positive feedback) keeps the pencil linear in q and in G::

    (E - B G Ca) x_dot = (F + B G Cv) x.

For an eigen-triplet ``(lambda, x, y)`` of the closed-loop pencil,
``dlambda/dp = y^H (dF/dp - lambda dE/dp) x / (y^H E x)``, which is Eq. 15 without inverting
``M_bar_s`` (it equals Eq. 15 with ``A_bar = E^-1 F``). :func:`eigen_derivatives` evaluates it for
every design variable at once from the structure of ``dF/dp`` and ``dE/dp`` (rank one or a single
block per variable), never forming an N x N matrix per variable.

A dynamic control law (:mod:`omase.control_law`: filter chains ``K_ij(s) = G_ij F_ij(s)``) adds the filters'
states ``x_f`` after the actuators and one filtered output ``z_l`` per filtered loop as an extra row of Cv / Ca;
the closed loop uses the augmented gains ``G_aug = [G with the filtered entries removed, G_ij at z_l]``
(:class:`LawPlacement`), so the pencil stays linear in q and G and every solver works on it unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .case import Actuator, Case, Sensor
from .control_law import ControlLaw
from .gaf import GAF
from .rfa import RFA


def case_gaf(case: Case):
    """The case's tabulated ``[Qs Qc](ik)`` as a cubic spline in k (the exact aerodynamics on the axis)."""
    return GAF(case.k, np.concatenate([case.Qs, case.Qc], axis=2))


@dataclass
class ASEModel:
    """Everything the pencil is built from.

    ``Ms, Ks, Bs`` (n, n), ``Mc`` (n, nc), ``rfa`` the Eq. 2 approximation of ``[Qs Qc]``, ``b``
    semichord, ``V`` true airspeed, ``actuators`` (one per surface), ``sensors`` and ``G``
    (n_actuators, n_sensors). ``surface_of`` maps actuator i to its column of ``Mc``/``Qc``.
    """

    Ms: np.ndarray
    Ks: np.ndarray
    Bs: np.ndarray
    Mc: np.ndarray
    rfa: RFA
    b: float
    V: float
    actuators: list[Actuator] = field(default_factory=list)
    sensors: list[Sensor] = field(default_factory=list)
    G: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    surface_of: list[int] = field(default_factory=list)
    surfaces: list[str] = field(default_factory=list)
    modes: list[str] | None = None
    design: dict | None = None  # structural design variables of the case (Eq. 25-26)
    gaf: object | None = None  # the tabulated Q(ik) the RFA approximates (frequency_domain.GAF), for verification
    law: ControlLaw | None = None  # filter chains on loops of G (omase.control_law); None: the static law u = G y

    @classmethod
    def from_case(cls, case: Case, rfa: RFA) -> ASEModel:
        """Model of a case with a given fit of its aerodynamics."""
        return cls(
            Ms=case.Ms,
            Ks=case.Ks,
            Bs=case.Bs,
            Mc=case.Mc,
            rfa=rfa,
            b=case.b,
            V=case.V,
            actuators=list(case.actuators),
            sensors=list(case.sensors),
            G=np.array(case.G, float),
            surface_of=[case.surfaces.index(a.surface) for a in case.actuators],
            surfaces=list(case.surfaces),
            modes=case.modes,
            design=case.design,
            gaf=case_gaf(case),
            law=getattr(case, "law", None),
        )

    @property
    def n(self) -> int:
        return self.Ms.shape[0]

    @property
    def n_act(self) -> int:
        return len(self.actuators)

    @property
    def n_sens(self) -> int:
        return len(self.sensors)

    def with_(self, **changes) -> ASEModel:
        """A copy with some fields replaced (e.g. ``V``, ``G``, ``Ks``)."""
        return replace(self, **changes)

    def pencil(self) -> Pencil:
        """Assemble the open-loop pencil of this model."""
        return assemble(self)


@dataclass
class LawPlacement:
    """Where the static gains go in a dynamic law's augmented gain matrix (na, ns + n_filtered): the gain of a
    filtered loop (i, j) multiplies its filter output ``z_l`` (column ns + l) instead of the sensor."""

    ns: int
    pairs: list[tuple[int, int]]

    @property
    def n_aug(self) -> int:
        return self.ns + len(self.pairs)

    def aug(self, G: np.ndarray) -> np.ndarray:
        G = np.asarray(G)
        if G.shape[1] == self.n_aug and self.pairs:
            return G  # already augmented
        Ga = np.zeros((G.shape[0], self.n_aug), dtype=G.dtype)
        Ga[:, : self.ns] = G
        for l, (i, j) in enumerate(self.pairs):
            Ga[i, self.ns + l] = G[i, j]
            Ga[i, j] = 0.0
        return Ga

    def column(self, i: int, j: int) -> int:
        """The column of the augmented gains where ``G[i, j]`` acts."""
        return self.ns + self.pairs.index((i, j)) if (i, j) in self.pairs else j

    def grad(self, dGa: np.ndarray) -> np.ndarray:
        """``d/dG`` from ``d/dG_aug`` (the transpose of :meth:`aug`)."""
        dG = np.array(dGa[:, : self.ns], copy=True)
        for l, (i, j) in enumerate(self.pairs):
            dG[i, j] = dGa[i, self.ns + l]
        return dG


@dataclass
class Pencil:
    """``E(q) x_dot = F(q) x + B u``; ``y = Cv x + Ca x_dot`` (dense arrays) and state slices."""

    E0: np.ndarray
    E1: np.ndarray
    F0: np.ndarray
    F1: np.ndarray
    B: np.ndarray
    Cv: np.ndarray
    Ca: np.ndarray
    xi: slice
    xd: slice
    xa: slice
    xac: slice
    model: ASEModel
    xl: slice = field(default_factory=lambda: slice(0, 0))  # the control law's filter states
    place: LawPlacement | None = None  # G (na, ns) -> the augmented gains of a dynamic law

    @property
    def N(self) -> int:
        return self.F0.shape[0]

    def gains(self, G: np.ndarray | None = None) -> np.ndarray:
        """The gains the closed loop uses: ``G`` itself, or for a dynamic law its augmented form."""
        G = self.model.G if G is None else G
        return G if self.place is None else self.place.aug(G)

    def closed(self, q: float, G: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Closed-loop ``(F, E)`` at dynamic pressure q with gains G (default: the model's)."""
        G = self.gains(G)
        F = self.F0 + q * self.F1
        E = self.E0 + q * self.E1
        if G.size:
            BG = self.B @ G
            F = F + BG @ self.Cv
            if np.any(self.Ca):
                E = E - BG @ self.Ca
        return F, E

    def A_bar(self, q: float, G: np.ndarray | None = None) -> np.ndarray:
        """The paper's explicit closed-loop system matrix ``A_bar = A + B G C`` (Eq. 9)."""
        F, E = self.closed(q, G)
        return np.linalg.solve(E, F)

    def with_arrays(self, **arrays: np.ndarray) -> Pencil:
        """The same layout with some of ``E0, E1, F0, F1, B, Cv, Ca`` replaced."""
        return replace(self, **{k: np.asarray(v) for k, v in arrays.items()})

    def actuator_rows(self, i: int) -> slice:
        """State indices ``(delta, delta_dot, delta_ddot)`` of actuator i."""
        s = self.xac.start + 3 * i
        return slice(s, s + 3)


def actuator_coefficients(a: float, w: float, z: float) -> tuple[np.ndarray, float]:
    """Last row of ``A_ac`` and the entry of ``B_ac`` for ``a w^2/((s+a)(s^2+2 z w s+w^2))`` (Eq. 6)."""
    row = np.array([-a * w * w, -(w * w + 2 * a * z * w), -(a + 2 * z * w)])
    return row, a * w * w


def actuator_coefficient_derivatives(a: float, w: float, z: float) -> dict[str, tuple[np.ndarray, float]]:
    """Derivatives of :func:`actuator_coefficients` with respect to a, omega and zeta (Eq. 29)."""
    return {
        "a": (np.array([-w * w, -2 * z * w, -1.0]), w * w),
        "omega": (np.array([-2 * a * w, -(2 * w + 2 * a * z), -2 * z]), 2 * a * w),
        "zeta": (np.array([0.0, -2 * a * w, -2 * w]), 0.0),
    }


def assemble(model: ASEModel) -> Pencil:
    """Open-loop plant (Eq. 4-5) with actuators (Eq. 6-7) and sensors (Eq. 8) as a pencil in q."""
    n, na, ns = model.n, model.n_act, model.n_sens
    rfa = model.rfa
    nL = rfa.n_states
    bv = model.b / model.V
    N = 2 * n + nL + 3 * na
    xi, xd, xa = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + nL)
    xac = slice(2 * n + nL, N)
    As0, As1, As2 = (A[:, :n] for A in (rfa.A0, rfa.A1, rfa.A2))
    Ac0, Ac1, Ac2 = (A[:, n:] for A in (rfa.A0, rfa.A1, rfa.A2))
    Es, Ec = rfa.E[:, :n], rfa.E[:, n:]

    # Complex inputs (complex-step checks of the assembly) give a complex pencil.
    dtype = np.result_type(
        model.Ms,
        model.Ks,
        model.Bs,
        model.Mc,
        float,
        *[np.asarray(v) for a in model.actuators for v in (a.a, a.omega, a.zeta)],
        *[s.modal for s in model.sensors],
    )
    E0 = np.eye(N, dtype=dtype)
    E0[xd, xd] = model.Ms
    E1 = np.zeros((N, N))
    E1[xd, xd] = bv * bv * As2
    F0 = np.zeros((N, N), dtype=dtype)
    F1 = np.zeros((N, N))
    F0[xi, xd] = np.eye(n)
    F0[xd, xi] = -model.Ks
    F0[xd, xd] = -model.Bs
    F1[xd, xi] = -As0
    F1[xd, xd] = -bv * As1
    F1[xd, xa] = -rfa.D
    F0[xa, xd] = Es
    F0[xa, xa] = np.diag(rfa.R) / bv
    B = np.zeros((N, na), dtype=dtype)
    for i, act in enumerate(model.actuators):
        j = model.surface_of[i]
        d0 = xac.start + 3 * i
        d1, d2 = d0 + 1, d0 + 2
        F0[xd, d2] = -model.Mc[:, j]
        F1[xd, d0] = -Ac0[:, j]
        F1[xd, d1] = -bv * Ac1[:, j]
        F1[xd, d2] = -bv * bv * Ac2[:, j]
        F0[xa, d1] = Ec[:, j]
        F0[d0, d1] = 1.0
        F0[d1, d2] = 1.0
        row, g = actuator_coefficients(act.a, act.omega, act.zeta)
        F0[d2, d0 : d0 + 3] = row
        B[d2, i] = g
    Cv = np.zeros((ns, N), dtype=dtype)
    Ca = np.zeros((ns, N), dtype=dtype)
    for j, s in enumerate(model.sensors):
        (Cv if s.kind == "rate" else Ca)[j, xd] = s.modal
    if model.law is None or not model.law.loops:
        return Pencil(E0, E1, F0, F1, B, Cv, Ca, xi, xd, xa, xac, model)
    return _with_law(Pencil(E0, E1, F0, F1, B, Cv, Ca, xi, xd, xa, xac, model), model.law)


def _with_law(P: Pencil, law: ControlLaw) -> Pencil:
    """The plant pencil with the filter chains of ``law``: per filtered loop l (sensor j, states s_l),
    ``x_l' = A_l x_l + B_l y_j`` (rows ``F0[s_l] = [B_l Cv_j, A_l]``, ``E0[s_l] = [-B_l Ca_j, I]``) and the output
    ``z_l = C_l x_l + D_l y_j`` (rows ``Cv[ns + l] = [D_l Cv_j, C_l]``, ``Ca[ns + l] = [D_l Ca_j, 0]``)."""
    N, ns, na = P.N, P.Cv.shape[0], P.B.shape[1]
    nl, nz = law.n_states, len(law.loops)
    Na = N + nl
    real = [x for lp in law.loops for x in lp.realise()]
    dtype = np.result_type(P.F0, P.E0, P.Cv, P.Ca, *real)

    def grow(M, rows, cols, dt=dtype):
        out = np.zeros((rows, cols), dtype=dt)
        out[: M.shape[0], : M.shape[1]] = M
        return out

    E0, F0 = grow(P.E0, Na, Na), grow(P.F0, Na, Na)
    E1, F1 = grow(P.E1, Na, Na, float), grow(P.F1, Na, Na, float)
    B = grow(P.B, Na, na, np.result_type(P.B))
    Cv, Ca = grow(P.Cv, ns + nz, Na), grow(P.Ca, ns + nz, Na)
    for l, (lp, sl) in enumerate(zip(law.loops, law.state_slices(N))):
        A_l, B_l, C_l, D_l = lp.realise()
        j = lp.sensor
        E0[sl, sl] = np.eye(A_l.shape[0])
        F0[sl, sl] = A_l
        F0[sl, :N] = B_l @ P.Cv[j : j + 1]
        E0[sl, :N] = -B_l @ P.Ca[j : j + 1]
        Cv[ns + l, :N] = D_l[0, 0] * P.Cv[j]
        Cv[ns + l, sl] = C_l[0]
        Ca[ns + l, :N] = D_l[0, 0] * P.Ca[j]
    place = LawPlacement(ns, [(lp.actuator, lp.sensor) for lp in law.loops])
    return replace(P, E0=E0, E1=E1, F0=F0, F1=F1, B=B, Cv=Cv, Ca=Ca, xl=slice(N, Na), place=place)


@dataclass
class EigenDerivatives:
    """``dlambda/dp`` of one eigenvalue for every design variable (Eq. 15, 16, 22-30).

    ``q`` scalar; ``G`` (na, ns); ``Ms, Ks, Bs`` (n, n) entry-wise; ``Mc`` (n, nc); ``a, omega,
    zeta`` (na,) per actuator; ``sensor`` (ns, n) entries of the sensor rows.
    """

    q: complex
    G: np.ndarray
    Ms: np.ndarray
    Ks: np.ndarray
    Bs: np.ndarray
    Mc: np.ndarray
    a: np.ndarray
    omega: np.ndarray
    zeta: np.ndarray
    sensor: np.ndarray
    law: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))  # per filter parameter (ControlLaw)


def real_mv(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``A @ v`` without numpy's copy of a real ``A`` to complex when ``v`` is complex (N^2 memory: at 2000 states
    each such copy costs more than the product)."""
    if np.isrealobj(A) and np.iscomplexobj(v):
        return A @ v.real + 1j * (A @ v.imag)
    return A @ v


def real_vm(v: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``v @ A``, likewise (:func:`real_mv`)."""
    if np.isrealobj(A) and np.iscomplexobj(v):
        return v.real @ A + 1j * (v.imag @ A)
    return v @ A


def eigen_derivatives(
    pencil: Pencil, q: float, G: np.ndarray, lam: complex, x: np.ndarray, y: np.ndarray
) -> EigenDerivatives:
    """Eigenvalue derivatives for every design variable from one eigen-triplet.

    ``x`` is the right and ``y`` the left eigenvector of the closed-loop pencil
    (``y^H F = lambda y^H E``). Eq. 22-23 (q), 24 (Ms, Ks, Mc), 28 (G), 29 (actuators) and
    30 (sensor rows), each written as a contraction with x and y.
    """
    m = pencil.model
    Ga = pencil.gains(G)
    yc = np.conj(y)
    yB = yc @ pencil.B  # (na,)
    yBG = yB @ Ga if Ga.size else np.zeros(pencil.Cv.shape[0], complex)
    # y^H E x of the closed loop E = E0 + q E1 - B G Ca from matrix-vector products: no N x N assembly (a quarter of
    # this function's time at 2000 states).
    yE1x, Cax = yc @ real_mv(pencil.E1, x), real_mv(pencil.Ca, x)
    den = yc @ real_mv(pencil.E0, x) + q * yE1x - yBG @ Cax
    xd = pencil.xd
    x_xi, x_xd = x[pencil.xi], x[xd]
    y_xd = yc[xd]
    dq = (yc @ real_mv(pencil.F1, x) - lam * yE1x) / den
    z = real_mv(pencil.Cv, x) + lam * Cax  # sensor (and filter) outputs of the mode (ns [+ nz],)
    dG = np.outer(yB, z) / den
    if pencil.place is not None:
        dG = pencil.place.grad(dG)
    dMs = -lam * np.outer(y_xd, x_xd) / den
    dKs = -np.outer(y_xd, x_xi) / den
    dBs = -np.outer(y_xd, x_xd) / den
    nc = m.Mc.shape[1]
    dMc = np.zeros((m.n, nc), dtype=complex)
    Gz = Ga @ z if Ga.size else np.zeros(m.n_act, complex)
    da = np.zeros(m.n_act, complex)
    dw = np.zeros(m.n_act, complex)
    dz = np.zeros(m.n_act, complex)
    for i, act in enumerate(m.actuators):
        rows = pencil.actuator_rows(i)
        x_ac = x[rows]
        dMc[:, m.surface_of[i]] += -y_xd * x_ac[2] / den
        r2 = yc[rows.start + 2]
        derivs = actuator_coefficient_derivatives(act.a, act.omega, act.zeta)
        da[i], dw[i], dz[i] = (r2 * (derivs[p][0] @ x_ac + derivs[p][1] * Gz[i]) / den for p in ("a", "omega", "zeta"))
    # A sensor row enters its own output and, through each filter on its loops, the filter's input B_l y_j and
    # feedthrough D_l y_j (Eq. 30 with the law).
    w = yBG[: m.n_sens].astype(complex)
    law_d = np.zeros(0, complex)
    if m.law is not None and m.law.loops:
        ns = m.n_sens
        for l, (lp, sl) in enumerate(zip(m.law.loops, m.law.state_slices(pencil.xl.start))):
            A_l, B_l, C_l, D_l = lp.realise()
            w[lp.sensor] += yBG[ns + l] * D_l[0, 0] + yc[sl] @ B_l[:, 0]
        law_d = _law_derivatives(pencil, m.law, lam, x, yc, yBG, den)
    dS = np.zeros((m.n_sens, m.n), dtype=complex)
    for j, s in enumerate(m.sensors):
        dS[j] = w[j] * x_xd * (1.0 if s.kind == "rate" else lam) / den
    return EigenDerivatives(dq, dG, dMs, dKs, dBs, dMc, da, dw, dz, dS, law_d)


PENCIL_ARRAYS = ("E0", "F0", "B", "Cv", "Ca")  # the design-dependent arrays (E1, F1 hold the RFA only)


def pencil_partials(model: ASEModel) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Sparse Jacobian of the pencil arrays with respect to the model inputs (Eq. 24, 29, 30 blocks).

    Returns ``{(array, input): (rows, cols, values)}`` with rows indexing the flattened array
    (``E0, F0`` (N, N), ``B`` (N, na), ``Cv, Ca`` (ns, N)) and cols the flattened input
    (``Ms, Ks, Bs`` (n, n), ``Mc`` (n, nc), ``actuator_a|omega|zeta`` (na,), ``sensor_c`` (ns, n)).
    Ms, Ks, Bs, Mc and sensor rows enter linearly (constant values); actuator parameters
    through the actuator rows (values at the model's parameters).
    """
    P = model.pencil()
    N, n, na = P.N, model.n, model.n_act
    nc = model.Mc.shape[1]
    k, l = np.divmod(np.arange(n * n), n)
    xd0, xi0 = P.xd.start, P.xi.start
    out: dict = {
        ("E0", "Ms"): ((xd0 + k) * N + xd0 + l, np.arange(n * n), np.ones(n * n)),
        ("F0", "Ks"): ((xd0 + k) * N + xi0 + l, np.arange(n * n), -np.ones(n * n)),
        ("F0", "Bs"): ((xd0 + k) * N + xd0 + l, np.arange(n * n), -np.ones(n * n)),
    }
    rows, cols = [], []
    for i in range(na):
        d2 = P.actuator_rows(i).start + 2
        j = model.surface_of[i]
        rows.append((xd0 + np.arange(n)) * N + d2)
        cols.append(np.arange(n) * nc + j)
    out[("F0", "Mc")] = (
        np.concatenate(rows) if rows else np.zeros(0, int),
        np.concatenate(cols) if cols else np.zeros(0, int),
        -np.ones(n * na),
    )
    for p in ("a", "omega", "zeta"):
        fr, fc, fv, br, bc, bv = [], [], [], [], [], []
        for i, act in enumerate(model.actuators):
            rws = P.actuator_rows(i)
            d2 = rws.start + 2
            drow, dg = actuator_coefficient_derivatives(act.a, act.omega, act.zeta)[p]
            ms = [1, 2] if p == "zeta" else [0, 1, 2]  # zeta multiplies the rate terms only (Eq. 29)
            fr += [d2 * N + rws.start + m for m in ms]
            fc += [i] * len(ms)
            fv += [drow[m] for m in ms]
            br.append(d2 * na + i)
            bc.append(i)
            bv.append(dg)
        out[("F0", f"actuator_{p}")] = (np.array(fr, int), np.array(fc, int), np.array(fv, float))
        if p != "zeta":  # B = a omega^2 (Eq. 6-7) does not depend on zeta
            out[("B", f"actuator_{p}")] = (np.array(br, int), np.array(bc, int), np.array(bv, float))
    for arr, kind in (("Cv", "rate"), ("Ca", "acceleration")):
        js = [j for j, s in enumerate(model.sensors) if s.kind == kind]
        r = [j * N + xd0 + kk for j in js for kk in range(n)]
        c = [j * n + kk for j in js for kk in range(n)]
        out[(arr, "sensor_c")] = (np.array(r, int), np.array(c, int), np.ones(len(r)))
    if model.law is not None and model.law.loops:
        _law_partials(model, P, out)
    return out


def _law_partials(model: ASEModel, P: Pencil, out: dict) -> None:
    """The filters' entries of :func:`pencil_partials`: the sensor rows through each filter's input ``B_l y_j``
    and feedthrough ``D_l y_j``, and every block parameter through ``(dA, dB, dC, dD)`` of its loop. The pattern
    is the whole of each filter's blocks (values may be zero at a point, the sparsity is fixed)."""
    N, n, ns = P.N, model.n, model.n_sens
    xd = np.arange(P.xd.start, P.xd.stop)
    law = model.law
    acc: dict[tuple[str, str], list] = {}

    def add(arr, inp, rows, cols, vals):
        r, c, v = acc.setdefault((arr, inp), ([], [], []))
        r.append(np.asarray(rows, int).ravel())
        c.append(np.asarray(cols, int).ravel())
        v.append(np.asarray(vals).ravel())

    columns = law.columns()  # a parameter shared by several loops (matrix form) gathers their entries
    for l, (lp, sl) in enumerate(zip(law.loops, law.state_slices(P.xl.start))):
        A_l, B_l, C_l, D_l = lp.realise()
        j, st = lp.sensor, np.arange(sl.start, sl.stop)
        rate = model.sensors[j].kind == "rate"
        inj, row = ("F0", 1.0) if rate else ("E0", -1.0)  # where B_l c_j sits: F0 (rate) or E0 (acceleration)
        out_arr = "Cv" if rate else "Ca"
        kk = np.arange(n)
        # sensor_c[j, k]: B_l at (s_l, xd_k) of F0/E0, D_l at (ns + l, xd_k) of Cv/Ca
        add(
            inj,
            "sensor_c",
            (st[:, None] * N + xd[None, :]),
            np.broadcast_to(j * n + kk, (st.size, n)),
            row * np.broadcast_to(B_l, (st.size, n)),
        )
        add(out_arr, "sensor_c", (ns + l) * N + xd, j * n + kk, np.full(n, D_l[0, 0]))
        cj = np.asarray(model.sensors[j].modal)
        for col, (dA, dB, dC, dD) in zip(columns[l], lp.derivatives().values()):
            add("F0", "law", (st[:, None] * N + st[None, :]), np.full((st.size, st.size), col), dA)
            add(inj, "law", (st[:, None] * N + xd[None, :]), np.full((st.size, n), col), row * np.outer(dB[:, 0], cj))
            add("Cv", "law", (ns + l) * N + st, np.full(st.size, col), dC[0])
            add(out_arr, "law", (ns + l) * N + xd, np.full(n, col), dD[0, 0] * cj)
    for (arr, inp), (r, c, v) in acc.items():
        if (arr, inp) in out:
            r0, c0, v0 = out[(arr, inp)]
            r, c, v = [r0, *r], [c0, *c], [v0, *v]
        out[(arr, inp)] = (np.concatenate(r), np.concatenate(c), np.concatenate(v))


def pencil_pattern(model: ASEModel) -> dict[str, np.ndarray]:
    """The entries of each pencil array that a model input can change: sorted flat indices, the union of the rows
    of :func:`pencil_partials` (``Ms`` in E0, ``Ks``, ``Bs``, ``Mc`` and the actuator rows in F0, the actuator gains
    in B, the sensor rows in Cv and Ca, a dynamic law's blocks). The other entries are constants of the layout (the
    identity blocks, the lag states, the actuator kinematics), so the values at the pattern are all a design passes
    from the assembly to the stability analysis, and the derivatives with respect to them all it needs."""
    rows: dict[str, list[np.ndarray]] = {k: [] for k in PENCIL_ARRAYS}
    for (arr, _), (r, _, _) in pencil_partials(model).items():
        rows[arr].append(np.asarray(r, int))
    return {k: np.unique(np.concatenate(v)) if v else np.zeros(0, int) for k, v in rows.items()}


def pencil_eigen_derivatives(
    pencil: Pencil,
    q: float,
    G: np.ndarray,
    lam: complex,
    x: np.ndarray,
    y: np.ndarray,
    at: dict[str, np.ndarray] | None = None,
) -> dict[str, np.ndarray | complex]:
    """``dlambda`` with respect to every entry of the pencil arrays, of G and of q (Eq. 15-16).

    For ``Fc = F0 + q F1 + B G Cv`` and ``Ec = E0 + q E1 - B G Ca``: ``dlambda/dF0 = conj(y) x^T / den``,
    ``dlambda/dE0 = -lambda conj(y) x^T / den``, and so on. Chained with :func:`pencil_partials`
    this gives exactly :func:`eigen_derivatives` (the paper's Eq. 15 with Eq. 24-30).

    ``at`` (e.g. :func:`pencil_pattern`): the pencil arrays' derivatives only at these flat indices, as 1-D arrays
    (each entry a product of two vector components: the cost of the pattern, not of N x N).
    """
    _, E = pencil.closed(q, G)
    Ga = pencil.gains(G)
    yc = np.conj(y)
    den = yc @ E @ x
    z = pencil.Cv @ x + lam * (pencil.Ca @ x)
    yB = yc @ pencil.B
    yBG = yB @ Ga if Ga.size else np.zeros(pencil.Cv.shape[0], complex)
    dG = np.outer(yB, z) / den
    Gz = Ga @ z if Ga.size else np.zeros(pencil.B.shape[1])

    def uv(k: str, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        # u v^T, whole or at the pattern: the same products, divided by den in the same order either way (a
        # round-off difference in these gradients moves the end of an optimiser that stops short, docs/benchmarks.md)
        if at is None:
            return np.outer(u, v)
        r, c = np.divmod(at[k], v.size)
        return u[r] * v[c]

    out: dict[str, np.ndarray | complex] = {
        "E0": -lam * (uv("E0", yc, x) / den),
        "F0": uv("F0", yc, x) / den,
        "B": uv("B", yc, Gz) / den,
        "Cv": uv("Cv", yBG, x) / den,
        "Ca": lam * uv("Ca", yBG, x) / den,
    }
    out["G"] = dG if pencil.place is None else pencil.place.grad(dG)
    out["q"] = (yc @ (pencil.F1 @ x) - lam * (yc @ (pencil.E1 @ x))) / den
    return out


def _law_derivatives(pencil: Pencil, law: ControlLaw, lam, x, yc, yBG, den) -> np.ndarray:
    """``dlambda/dp`` for every filter parameter p (in the order of :meth:`ControlLaw.parameters`): with the loop's
    realisation derivatives ``(dA, dB, dC, dD)``, states ``s_l``, sensor output ``z_j = Cv_j x + lambda Ca_j x``,
    ``dlambda = [y_l^H dA x_l + (y_l^H dB) z_j + (y^H B G_aug)_l (dD z_j + dC x_l)] / (y^H E x)``."""
    N = pencil.xl.start
    ns = pencil.place.ns
    columns = law.columns()
    out = np.zeros(int(max((c.max() + 1 for c in columns if c.size), default=0)), complex)
    for l, (lp, sl) in enumerate(zip(law.loops, law.state_slices(N))):
        j = lp.sensor
        zj = pencil.Cv[j, :N] @ x[:N] + lam * (pencil.Ca[j, :N] @ x[:N])
        for col, (dA, dB, dC, dD) in zip(columns[l], lp.derivatives().values()):
            v = yc[sl] @ dA @ x[sl] + (yc[sl] @ dB[:, 0]) * zj + yBG[ns + l] * (dD[0, 0] * zj + dC[0] @ x[sl])
            out[col] += v / den  # a matrix entry shared by several loops: the sum over them
    return out


def model_inputs(model: ASEModel) -> dict[str, np.ndarray]:
    """The model's values of the inputs a pencil is assembled from: ``Ms, Ks, Bs, Mc``, actuator
    ``a, omega, zeta`` (per actuator) and ``sensor_c`` (the sensor rows)."""
    return {
        "Ms": model.Ms,
        "Ks": model.Ks,
        "Bs": model.Bs,
        "Mc": model.Mc,
        "actuator_a": np.array([a.a for a in model.actuators], float),
        "actuator_omega": np.array([a.omega for a in model.actuators], float),
        "actuator_zeta": np.array([a.zeta for a in model.actuators], float),
        "sensor_c": np.array([s.modal for s in model.sensors], float).reshape(model.n_sens, model.n),
    } | ({"law": law_vector(model)} if model.law is not None and model.law.loops else {})


def model_with_inputs(model: ASEModel, values: dict[str, np.ndarray]) -> ASEModel:
    """A copy of ``model`` with some of the :func:`model_inputs` replaced."""
    changes: dict = {k: np.asarray(values[k]) for k in ("Ms", "Ks", "Bs", "Mc") if k in values}
    if any(f"actuator_{p}" in values for p in ("a", "omega", "zeta")):
        acts = []
        for i, a in enumerate(model.actuators):
            acts.append(
                Actuator(
                    a.surface,
                    values.get("actuator_a", [x.a for x in model.actuators])[i],
                    values.get("actuator_omega", [x.omega for x in model.actuators])[i],
                    values.get("actuator_zeta", [x.zeta for x in model.actuators])[i],
                )
            )
        changes["actuators"] = acts
    if "sensor_c" in values:
        c = np.asarray(values["sensor_c"]).reshape(model.n_sens, model.n)
        changes["sensors"] = [
            Sensor(s.name, s.kind, c[j].copy(), s.location, s.modal_d) for j, s in enumerate(model.sensors)
        ]
    if "law" in values and model.law is not None:
        acts, sens = [a.surface for a in model.actuators], [s.name for s in model.sensors]
        changes["law"] = model.law.with_vector(np.asarray(values["law"]), acts, sens)
    return model.with_(**changes)


def law_vector(model: ASEModel) -> np.ndarray:
    """The filter parameters of a dynamic law in :meth:`ControlLaw.parameters` order (the ``law`` input)."""
    acts, sens = [a.surface for a in model.actuators], [s.name for s in model.sensors]
    return np.array(model.law.vector(acts, sens), float)
