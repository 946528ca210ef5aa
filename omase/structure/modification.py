"""Structural modification in a fixed modal basis (Eq. 25-26).

Finite-element stiffness and mass linear in the design variables (gauges, stiffness scales,
lumped masses): ``K(p) = K0 + sum_i p_i K_i/p_i``, ``M(p) = M0 + sum_i p_i M_i/p_i``. In the fixed
basis of vibration modes ``Psi`` and control-mode deflections ``Psi_c`` the generalized matrices are
``Ks = Psi^T K Psi``, ``Ms = Psi^T M Psi``, ``Mc = Psi^T M Psi_c`` (no longer diagonal), and their
derivatives are the constant reduced matrices of Eq. 25 with Eq. 26.

Structural damping may follow the structure: modal damping ``zeta`` of the current modes,
``Bs = 2 zeta Ms X diag(omega) X^T Ms`` (X the modes of ``(Ks, Ms)``, mass-normalised), written without the modes
as ``Bs = 2 zeta L sqrt(L^-1 Ks L^-T) L^T`` with ``Ms = L L^T`` (:func:`modal_damping`), so that a fresh modal
analysis and the fixed basis damp the same modes alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import CaseError
from .beam import rigid_zeroed


@dataclass
class ModalBasis:
    """Reduced design-variable matrices in a fixed modal basis.

    ``Ks0, Ms0`` (n, n) and ``Mc0`` (n, nc) are the generalized matrices of ``K0, M0``;
    ``dKs, dMs`` (np, n, n) and ``dMc`` (np, n, nc) the constant derivatives (Eq. 25-26).
    ``mass0`` and ``dmass`` (np,) give the physical structural mass ``mass0 + sum_i p_i dmass_i``
    (for a mass penalty; zero when not given). ``zeta``: the structural damping ``Bs`` is the modal damping
    ``zeta`` of the modes at ``p`` (:func:`modal_damping`) instead of the case's fixed ``Bs``.
    """

    names: list[str]
    Ks0: np.ndarray
    Ms0: np.ndarray
    Mc0: np.ndarray
    dKs: np.ndarray
    dMs: np.ndarray
    dMc: np.ndarray
    mass0: float = 0.0
    dmass: np.ndarray | None = None
    zeta: float | None = None  # modal damping of the current modes (Bs follows the structure); None: Bs fixed

    def __post_init__(self):
        self.dmass = np.zeros(len(self.names)) if self.dmass is None else np.asarray(self.dmass, float)

    def mass(self, p: np.ndarray) -> float:
        """Structural mass at design variables ``p`` (linear, like the matrices)."""
        return self.mass0 + np.asarray(p) @ self.dmass

    @property
    def n_vars(self) -> int:
        return len(self.names)

    @classmethod
    def from_fe(cls, Psi, K0, M0, dK, dM, names, Psi_c=None, mass0: float = 0.0, dmass=None) -> ModalBasis:
        """Reduce FE matrices: ``dK[i] = K_i/p_i``, ``dM[i] = M_i/p_i`` (dense or scipy sparse)."""
        Psi = np.asarray(Psi, float)
        Psi_c = np.zeros((Psi.shape[0], 0)) if Psi_c is None else np.asarray(Psi_c, float)

        def red(A, B):
            return np.asarray(Psi.T @ (A @ B))

        return cls(
            list(names),
            red(K0, Psi),
            red(M0, Psi),
            red(M0, Psi_c),
            np.array([red(A, Psi) for A in dK]).reshape(len(names), Psi.shape[1], Psi.shape[1]),
            np.array([red(A, Psi) for A in dM]).reshape(len(names), Psi.shape[1], Psi.shape[1]),
            np.array([red(A, Psi_c) for A in dM]).reshape(len(names), Psi.shape[1], Psi_c.shape[1]),
            mass0,
            dmass,
        )

    @classmethod
    def from_design(cls, d: dict) -> ModalBasis:
        """The basis of a case's design arrays (``structure.design``: names, Ms0..dMc, and where given mass0, dmass,
        zeta)."""
        return cls(
            [str(x) for x in d["names"]],
            d["Ks0"],
            d["Ms0"],
            d["Mc0"],
            d["dKs"],
            d["dMs"],
            d["dMc"],
            float(d.get("mass0", 0.0)),
            d.get("dmass"),
            None if "zeta" not in d else float(d["zeta"]),
        )

    @classmethod
    def scaling_generalized(cls, Ms: np.ndarray, Ks: np.ndarray, Mc: np.ndarray, variables: dict) -> ModalBasis:
        """Design variables that scale entries of given generalized matrices (Psi = I).

        ``variables = {name: {"Ks": [[k, l], ...], "Ms": [...], "Mc": [...]}}``: at ``p = 1`` the
        matrices are the given ones; each listed entry is ``p`` times its nominal value.
        """
        names = list(variables)
        n, nc = Ms.shape[0], Mc.shape[1]
        dKs = np.zeros((len(names), n, n))
        dMs = np.zeros((len(names), n, n))
        dMc = np.zeros((len(names), n, nc))
        Ks0, Ms0, Mc0 = Ks.copy(), Ms.copy(), Mc.copy()
        for v, name in enumerate(names):
            for mat, d, fixed in (("Ks", dKs, Ks0), ("Ms", dMs, Ms0), ("Mc", dMc, Mc0)):
                shape = {"Ks": Ks, "Ms": Ms, "Mc": Mc}[mat].shape
                for entry in variables[name].get(mat, []):
                    k, l = _entry(entry, shape, f"{name}.{mat}")
                    nominal = {"Ks": Ks, "Ms": Ms, "Mc": Mc}[mat][k, l]
                    d[v, k, l] = nominal
                    fixed[k, l] -= nominal
        return cls(names, Ks0, Ms0, Mc0, dKs, dMs, dMc)


def _entry(entry, shape: tuple, where: str) -> tuple[int, int]:
    """A matrix entry ``[k, l]`` of a structural design variable: two integer indices inside ``shape``."""
    ok = isinstance(entry, (list, tuple)) and len(entry) == 2
    ok = ok and all(isinstance(i, (int, np.integer)) and not isinstance(i, bool) for i in entry)
    if not ok or not all(0 <= int(i) < m for i, m in zip(entry, shape)):
        raise CaseError(
            "struct", where, f"entry {entry!r} is not an index pair [k, l] of a {shape[0]} x {shape[1]} matrix"
        )
    return int(entry[0]), int(entry[1])


def modified_matrices(basis: ModalBasis, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Ms, Ks, Mc`` at design variables ``p`` (Eq. 25 integrated: linear in p by Eq. 26)."""
    p = np.asarray(p)  # complex inputs pass through (complex-step checks)
    Ms = basis.Ms0 + np.einsum("i,ikl->kl", p, basis.dMs)
    Ks = basis.Ks0 + np.einsum("i,ikl->kl", p, basis.dKs)
    Mc = basis.Mc0 + np.einsum("i,ikl->kl", p, basis.dMc)
    return Ms, Ks, Mc


def _sqrt_parts(Ms: np.ndarray, Ks: np.ndarray):
    """``L`` (Ms = L L^T), the eigen-decomposition ``A = L^-1 Ks L^-T = V diag(lam) V^T`` and ``sigma = sqrt(lam)``
    (the rigid-body modes' eigenvalues taken as zero, :func:`omase.structure.beam.rigid_zeroed`)."""
    L = np.linalg.cholesky(0.5 * (Ms + Ms.T))
    Li = sla.solve_triangular(L, np.eye(L.shape[0]), lower=True)
    A = Li @ Ks @ Li.T
    lam, V = np.linalg.eigh(0.5 * (A + A.T))
    return L, Li, A, V, np.sqrt(np.maximum(rigid_zeroed(lam), 0.0))


def modal_damping(Ms: np.ndarray, Ks: np.ndarray, zeta: float) -> np.ndarray:
    """``Bs = 2 zeta L S L^T``, ``S = sqrt(L^-1 Ks L^-T)``, ``Ms = L L^T``: modal damping ``zeta`` of every mode of
    ``(Ks, Ms)`` (in modal coordinates ``X^T Bs X = diag(2 zeta omega)``); rigid-body modes undamped."""
    L, _, _, V, sig = _sqrt_parts(Ms, Ks)
    S = (V * sig) @ V.T
    return 2.0 * zeta * (L @ S @ L.T)


def modal_damping_derivatives(
    Ms: np.ndarray, Ks: np.ndarray, zeta: float, dMs: np.ndarray, dKs: np.ndarray
) -> np.ndarray:
    """Derivatives of :func:`modal_damping` along the directions ``(dMs[i], dKs[i])`` (nv, n, n): ``(nv, n, n)``.

    With ``Ms = L L^T``: ``dL = L Phi(L^-1 dMs L^-T)`` (Phi: the lower triangle, half the diagonal),
    ``dA = L^-1 dKs L^-T - W A - A W^T`` (``W = L^-1 dL``) and in the eigenvectors V of A the square root's
    derivative ``(V^T dS V)_kl = (V^T dA V)_kl / (sigma_k + sigma_l)`` (zero where both are rigid-body modes, whose
    ``dA`` entries vanish: a structural change leaves them rigid)."""
    L, Li, A, V, sig = _sqrt_parts(Ms, Ks)
    S = (V * sig) @ V.T
    den = sig[:, None] + sig[None, :]
    inv = np.divide(1.0, den, out=np.zeros_like(den), where=den > 1e-9 * max(sig.max(), 1e-300))
    out = np.empty((len(dMs), *Ms.shape))
    for i, (dM, dK) in enumerate(zip(dMs, dKs)):
        X = Li @ dM @ Li.T
        W = np.tril(X, -1) + 0.5 * np.diag(np.diag(X))  # L^-1 dL
        dL = L @ W
        dA = Li @ dK @ Li.T - W @ A - A @ W.T
        dS = V @ ((V.T @ dA @ V) * inv) @ V.T
        out[i] = 2.0 * zeta * (dL @ S @ L.T + L @ dS @ L.T + L @ S @ dL.T)
    return out
