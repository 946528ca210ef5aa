"""A fixed modal basis that follows the structure: the vibration modes of several designs in one Ritz basis.

Structural design variables act in a fixed basis through Eq. 25-26 (``Ks = Psi^T K(p) Psi``, linear in
``p``), exact for the FE model restricted to the span of ``Psi``. With the baseline modes alone that span
misses the modes of a design far from the baseline (the AFW-like wing: 14 % in q_f at its structural design).
Here the basis spans the lowest modes of a set of sample designs (the baseline, each variable at its bounds,
all variables at their bounds): a Rayleigh-Ritz basis in the spirit of Karpel and Raveh's fictitious-mass
modes (a fixed basis valid for large changes, one set of generalized aerodynamic forces), built from the
modified structures themselves because the changes here are not local. The stacked modes are orthonormalised
in the baseline mass and truncated by their singular values; the kept vectors are rotated to the vibration
modes of the reduced baseline problem, so at the baseline ``Ms = I`` and ``Ks = diag(omega^2)``, the first
coordinates are the baseline modes themselves and the others the basis's higher "modes".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .beam import rigid_zeroed


@dataclass
class DesignBasis:
    """The basis ``Psi`` (n_dof, n) on all FE dofs, its reduced baseline frequencies ``omega`` (n,) [rad/s],
    the normalised singular values of the sample modes beyond the baseline's (all of them; ``n - n_baseline``
    kept), the sample ``designs`` (nd, nv) the modes came from and the count of baseline modes ``n_baseline``."""

    Psi: np.ndarray
    omega: np.ndarray
    singular_values: np.ndarray
    designs: np.ndarray
    n_baseline: int

    @property
    def n(self) -> int:
        return self.Psi.shape[1]

    @property
    def dropped(self) -> float:
        """The largest normalised singular value left out (0 when every direction is kept)."""
        s, kept = self.singular_values, self.n - self.n_baseline
        return float(s[kept]) if s.size > kept else 0.0


def sample_designs(p0: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The designs whose modes the basis spans: ``p0``; each variable alone at its lower and at its upper bound
    (where the bound differs from ``p0``); every variable at its lower bound; every variable at its upper bound.
    """
    p0, lower, upper = (np.asarray(x, float) for x in (p0, lower, upper))
    out = [p0]
    for i in range(p0.size):
        for bound in (lower[i], upper[i]):
            if bound != p0[i]:
                p = p0.copy()
                p[i] = bound
                out.append(p)
    for p in (lower, upper):
        if not any(np.array_equal(p, q) for q in out):
            out.append(p.copy())
    return np.array(out)


def multi_design_basis(
    mode_sets: list[np.ndarray], K0: np.ndarray, M0: np.ndarray, n_basis: int, designs: np.ndarray | None = None
) -> DesignBasis:
    """One Ritz basis of ``n_basis`` vectors spanning the mode shapes ``mode_sets`` (each (n_dof, m), the first
    the baseline's) of the baseline FE matrices ``K0, M0`` (n_dof, n_dof; ``M0`` positive definite).

    The baseline modes ``mode_sets[0]`` are kept whole; the other shapes, with their baseline-mode content
    removed (``M0``-orthogonal projection), are orthonormalised in ``M0`` by a singular value decomposition of
    ``L^T V`` (``M0 = L L^T``) and their leading directions added up to ``n_basis``. The space is rotated to the
    modes of ``(Psi^T K0 Psi, Psi^T M0 Psi)``: the baseline modes come out first (exactly: they lie in it),
    mass-normalised, the largest component of each positive.
    """
    V0 = np.asarray(mode_sets[0], float)
    V = np.column_stack(mode_sets[1:]) if len(mode_sets) > 1 else np.zeros((V0.shape[0], 0))
    m0 = V0.shape[1]
    if not m0 <= n_basis <= m0 + V.shape[1]:
        raise ValueError(f"n_basis = {n_basis}: between the {m0} baseline modes and the {m0 + V.shape[1]} sample modes")
    L = np.linalg.cholesky(M0)
    B0, _ = np.linalg.qr(L.T @ V0)  # the baseline modes, orthonormal in the mass metric
    R = L.T @ V
    R -= B0 @ (B0.T @ R)
    R -= B0 @ (B0.T @ R)  # twice: the projection to round-off
    U, s, _ = np.linalg.svd(R, full_matrices=False)
    W = sla.solve_triangular(L.T, np.column_stack([B0, U[:, : n_basis - m0]]), lower=False)  # W^T M0 W = I
    Kr = W.T @ K0 @ W
    w2, X = sla.eigh(0.5 * (Kr + Kr.T))
    Psi = W @ X
    for j in range(n_basis):  # the sign convention of omase.structure.beam.modal_analysis
        if Psi[np.argmax(np.abs(Psi[:, j])), j] < 0:
            Psi[:, j] *= -1
    w2 = rigid_zeroed(w2)
    s = s / s[0] if s.size else s
    designs = np.asarray(designs, float) if designs is not None else np.zeros((0, 0))
    return DesignBasis(Psi, np.sqrt(np.maximum(w2, 0.0)), s, designs, m0)
