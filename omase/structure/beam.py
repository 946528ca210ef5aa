"""Bending-torsion beam finite elements for wings, modal analysis and modal interpolation.

Nodes along the span ``y`` carry ``(w, w', phi)``: bending deflection (up), bending slope and
twist (nose up) about the elastic axis. Euler-Bernoulli bending (cubic Hermite), St-Venant
torsion (linear), distributed mass with the centre of mass ``x_cg`` aft of the elastic axis
(static unbalance ``S = m x_cg``, kinetic energy ``m (w_dot - x_cg phi_dot)^2 / 2``) and torsional
inertia ``I_alpha`` about the elastic axis, plus lumped masses with offset and inertia.

Boundary conditions: ``cantilever`` (root clamped) or ``free-roll`` (antisymmetric half wing
free to roll about the root axis: ``w = phi = 0`` at the root, slope free, so roll is a rigid-body
mode). Per-element stiffness scales and lumped masses are design variables whose matrices are
linear in the variable (``K_i/p_i``, ``M_i/p_i`` of Eq. 26).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

DOF = 3  # (w, w', phi) per node


@dataclass
class LumpedMass:
    """A point mass at node ``node``: mass ``m``, offset ``x`` aft of the elastic axis, pitch
    inertia ``I`` about its own centre of mass."""

    node: int
    m: float
    x: float = 0.0
    I: float = 0.0


@dataclass
class Beam:
    """Beam data: node stations ``y`` (nn,) and per-element properties (ne,)."""

    y: np.ndarray
    EI: np.ndarray
    GJ: np.ndarray
    m: np.ndarray
    x_cg: np.ndarray
    I_alpha: np.ndarray
    bc: str = "cantilever"
    lumped: list[LumpedMass] = field(default_factory=list)

    @classmethod
    def uniform(cls, span: float, n_el: int, EI, GJ, m, x_cg, I_alpha, bc="cantilever") -> Beam:
        ones = np.ones(n_el)
        return cls(np.linspace(0.0, span, n_el + 1), EI * ones, GJ * ones, m * ones, x_cg * ones, I_alpha * ones, bc)

    @property
    def n_el(self) -> int:
        return self.y.size - 1

    @property
    def n_dof(self) -> int:
        return DOF * self.y.size

    def fixed_dofs(self) -> list[int]:
        if self.bc == "cantilever":
            return [0, 1, 2]
        if self.bc == "free-roll":
            return [0, 2]
        raise ValueError(f"unknown boundary condition {self.bc!r} (cantilever or free-roll)")

    def free_dofs(self) -> np.ndarray:
        fixed = set(self.fixed_dofs())
        return np.array([d for d in range(self.n_dof) if d not in fixed], int)


def _element_matrices(L: float, EI: float, GJ: float, m: float, S: float, Ia: float):
    """Element stiffness and consistent mass (6 x 6) in local dofs (w1, w1', phi1, w2, w2', phi2)."""
    kb = (
        EI
        / L**3
        * np.array(
            [
                [12, 6 * L, -12, 6 * L],
                [6 * L, 4 * L * L, -6 * L, 2 * L * L],
                [-12, -6 * L, 12, -6 * L],
                [6 * L, 2 * L * L, -6 * L, 4 * L * L],
            ]
        )
    )
    kt = GJ / L * np.array([[1, -1], [-1, 1]])
    mb = (
        m
        * L
        / 420
        * np.array(
            [
                [156, 22 * L, 54, -13 * L],
                [22 * L, 4 * L * L, 13 * L, -3 * L * L],
                [54, 13 * L, 156, -22 * L],
                [-13 * L, -3 * L * L, -22 * L, 4 * L * L],
            ]
        )
    )
    mt = Ia * L / 6 * np.array([[2, 1], [1, 2]])
    # Coupling -S int N_w^T N_phi dy (Hermite x linear shape functions, exact integrals).
    cw = L * np.array([[7 / 20, 3 / 20], [L / 20, L / 30], [3 / 20, 7 / 20], [-L / 30, -L / 20]])
    b, t = [0, 1, 3, 4], [2, 5]
    K, Kt, M = np.zeros((6, 6)), np.zeros((6, 6)), np.zeros((6, 6))
    K[np.ix_(b, b)] = kb
    Kt[np.ix_(t, t)] = kt
    M[np.ix_(b, b)] = mb
    M[np.ix_(t, t)] = mt
    M[np.ix_(b, t)] = -S * cw
    M[np.ix_(t, b)] = -S * cw.T
    return K, Kt, M


def _scatter(A: np.ndarray, Ae: np.ndarray, e: int) -> None:
    idx = np.arange(DOF * e, DOF * e + 2 * DOF)
    A[np.ix_(idx, idx)] += Ae


def assemble(beam: Beam) -> tuple[np.ndarray, np.ndarray, dict[str, list[np.ndarray]]]:
    """Full (unconstrained) K and M, and per-variable matrices for the design variables.

    Returns ``(K, M, parts)`` with ``parts["EI"][e]`` = dK/d(scale of EI_e), ``parts["GJ"][e]``,
    ``parts["mass"][j]`` = dM/d(scale of lumped mass j): each linear in its variable (Eq. 26).
    """
    n = beam.n_dof
    K, M = np.zeros((n, n)), np.zeros((n, n))
    parts: dict[str, list[np.ndarray]] = {"EI": [], "GJ": [], "mass": []}
    for e in range(beam.n_el):
        L = beam.y[e + 1] - beam.y[e]
        kb, kt, me = _element_matrices(L, beam.EI[e], beam.GJ[e], beam.m[e], beam.m[e] * beam.x_cg[e], beam.I_alpha[e])
        Pb, Pt = np.zeros((n, n)), np.zeros((n, n))
        _scatter(Pb, kb, e)
        _scatter(Pt, kt, e)
        K += Pb + Pt
        parts["EI"].append(Pb)
        parts["GJ"].append(Pt)
        _scatter(M, me, e)
    for lm in beam.lumped:
        P = np.zeros((n, n))
        i = DOF * lm.node
        w, p = i, i + 2
        P[w, w] += lm.m
        P[w, p] += -lm.m * lm.x
        P[p, w] += -lm.m * lm.x
        P[p, p] += lm.m * lm.x**2 + lm.I
        M += P
        parts["mass"].append(P)
    return K, M, parts


@dataclass
class Modes:
    """Natural frequencies ``omega`` (n,) and mass-normalised mode shapes ``phi`` (n_dof, n) on all
    dofs (constrained ones zero)."""

    omega: np.ndarray
    phi: np.ndarray


def rigid_zeroed(w2: np.ndarray) -> np.ndarray:
    """Squared natural frequencies with the rigid-body ones set to zero: those within the eigen-solver's round-off
    of zero (a thousand times eps of the largest; the AFW-like wing's roll mode sits at 5e-18 of it). A fixed
    fraction such as 1e-9 zeroed real bending modes of fine meshes: the Goland wing's first is 1.3e-9 of its
    40-element mesh's largest, 4e-10 with a soft root zone."""
    w2 = np.asarray(w2, float)
    return np.where(np.abs(w2) < 1e3 * np.finfo(float).eps * np.abs(w2).max(), 0.0, w2)


def modal_analysis(beam: Beam, n_modes: int, K: np.ndarray | None = None, M: np.ndarray | None = None) -> Modes:
    """Lowest ``n_modes`` natural modes (rigid-body modes first for free-roll), mass-normalised."""
    if K is None or M is None:
        K, M, _ = assemble(beam)
    f = beam.free_dofs()
    w2, v = sla.eigh(K[np.ix_(f, f)], M[np.ix_(f, f)])
    w2 = rigid_zeroed(w2)
    phi = np.zeros((beam.n_dof, n_modes))
    phi[f] = v[:, :n_modes]
    # Sign convention: the largest tip component positive, so modes are reproducible.
    for j in range(n_modes):
        k = np.argmax(np.abs(phi[:, j]))
        if phi[k, j] < 0:
            phi[:, j] *= -1
    return Modes(np.sqrt(np.maximum(w2[:n_modes], 0.0)), phi)


def _locate(beam: Beam, y: float) -> tuple[int, float, float]:
    e = int(np.clip(np.searchsorted(beam.y, y, side="right") - 1, 0, beam.n_el - 1))
    L = beam.y[e + 1] - beam.y[e]
    return e, (y - beam.y[e]) / L, L


def interpolate(beam: Beam, phi: np.ndarray, y: float, x: float = 0.0) -> dict[str, np.ndarray]:
    """Modal quantities at span ``y`` and chord offset ``x`` (aft of the elastic axis), per mode.

    ``z`` = deflection up ``w - x phi``, ``slope`` = bending slope ``w'``, ``twist`` = ``phi``,
    and their derivatives with respect to the position: ``dz_dy``, ``dz_dx``, ``dslope_dy``,
    ``dtwist_dy`` (for sensor-location derivatives, Eq. 30). The interpolation is the elements'
    own shape functions (cubic Hermite in bending, linear in torsion).
    """
    e, s, L = _locate(beam, y)
    i = DOF * e
    q = phi[i : i + 2 * DOF]  # (6, n)
    h = np.array([1 - 3 * s * s + 2 * s**3, L * (s - 2 * s * s + s**3), 3 * s * s - 2 * s**3, L * (-s * s + s**3)])
    dh = np.array([-6 * s + 6 * s * s, L * (1 - 4 * s + 3 * s * s), 6 * s - 6 * s * s, L * (-2 * s + 3 * s * s)]) / L
    d2h = np.array([-6 + 12 * s, L * (-4 + 6 * s), 6 - 12 * s, L * (-2 + 6 * s)]) / L**2
    wq = q[[0, 1, 3, 4]]
    tq = q[[2, 5]]
    w, dw, d2w = h @ wq, dh @ wq, d2h @ wq
    tw = np.array([1 - s, s]) @ tq
    dtw = np.array([-1.0, 1.0]) @ tq / L
    return {
        "z": w - x * tw,
        "slope": dw,
        "twist": tw,
        "dz_dy": dw - x * dtw,
        "dz_dx": -tw,
        "dslope_dy": d2w,
        "dtwist_dy": dtw,
    }
