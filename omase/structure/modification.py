"""Structural modification in a fixed modal basis (Eq. 25-26).

Finite-element stiffness and mass linear in the design variables (gauges, stiffness scales,
lumped masses): ``K(p) = K0 + sum_i p_i K_i/p_i``, ``M(p) = M0 + sum_i p_i M_i/p_i``. In the fixed
basis of vibration modes ``Psi`` and control-mode deflections ``Psi_c`` the generalized matrices are
``Ks = Psi^T K Psi``, ``Ms = Psi^T M Psi``, ``Mc = Psi^T M Psi_c`` (no longer diagonal), and their
derivatives are the constant reduced matrices of Eq. 25 with Eq. 26.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CaseError


@dataclass
class ModalBasis:
    """Reduced design-variable matrices in a fixed modal basis.

    ``Ks0, Ms0`` (n, n) and ``Mc0`` (n, nc) are the generalized matrices of ``K0, M0``;
    ``dKs, dMs`` (np, n, n) and ``dMc`` (np, n, nc) the constant derivatives (Eq. 25-26).
    ``mass0`` and ``dmass`` (np,) give the physical structural mass ``mass0 + sum_i p_i dmass_i``
    (for a mass penalty; zero when not given).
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
