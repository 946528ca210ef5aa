"""Design modes: the lowest vibration modes of a design, in a larger fixed basis, as the basis of the next cycle.

A fixed Ritz basis that spans the structure's modes across the design box (:mod:`omase.structure.basis`) keeps
Eq. 25-26 valid for large changes, but with many vectors its aerodynamics are hard to fit: the Goland wing's 20
zone-basis vectors reach 9000 rad/s (k = 59), and no minimum-state fit of all of them holds at the flutter point
without spurious high-frequency roots. The design-mode path reduces that basis once per design cycle, as NASTRAN
SOL 200 updates the modes every cycle: at the cycle's design ``p_r`` the lowest ``n`` modes ``T`` of the basis
problem ``(Ks(p_r), Ms(p_r))`` (each column a vector of basis coordinates) give a case whose structure is the
basis's Eq. 25-26 projected on ``T`` (``T^T Ks(p) T``: still linear in ``p``, a Rayleigh-Ritz reduction in the
span of ``T``), whose GAFs are ``T^T Q(ik) T`` of the basis's stored tables (no new aerodynamic solve) and whose
sensor rows are the basis's times ``T``. Within the cycle the optimiser sees that case, its fit and its analytic
derivatives; the next cycle starts from the design reached with that design's modes.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg as sla

from ..case.model import Case
from .beam import rigid_zeroed
from .modification import ModalBasis, modal_damping, modified_matrices


def design_modes(basis: ModalBasis, p: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The lowest ``n`` vibration modes of a fixed-basis design at ``p``: ``(T, omega)``.

    ``T`` (n_basis, n) are the modes of ``(Ks(p), Ms(p))`` of Eq. 25-26 in basis coordinates, mass-normalised
    (``T^T Ms(p) T = I``, ``T^T Ks(p) T = diag(omega^2)``), the largest entry of each column positive; ``omega``
    (n,) their natural frequencies [rad/s] (rigid-body modes exactly 0).
    """
    Ms, Ks, _ = modified_matrices(basis, np.asarray(p, float))
    if not 0 < n <= Ms.shape[0]:
        raise ValueError(f"n = {n} design modes: between 1 and the {Ms.shape[0]} basis vectors")
    w2, T = sla.eigh(0.5 * (Ks + Ks.T), 0.5 * (Ms + Ms.T), subset_by_index=[0, n - 1])
    for j in range(n):  # the sign convention of omase.structure.beam.modal_analysis
        if T[np.argmax(np.abs(T[:, j])), j] < 0:
            T[:, j] *= -1
    return T, np.sqrt(np.maximum(rigid_zeroed(w2), 0.0))


def _project_design(d: dict, T: np.ndarray, p: np.ndarray) -> dict:
    """The design arrays of Eq. 25-26 in the span of ``T``: ``T^T A T`` for each square array, ``T^T A`` for the
    control-mode columns; the design point ``p``; the bounds, mass and damping as they were."""
    out = {k: v for k, v in d.items() if k not in ("Ks0", "Ms0", "Mc0", "dKs", "dMs", "dMc")}
    for key in ("Ks", "Ms"):
        out[f"{key}0"] = T.T @ d[f"{key}0"] @ T
        out[f"d{key}"] = np.einsum("ka,ikl,lb->iab", T, d[f"d{key}"], T)
    out["Mc0"] = T.T @ d["Mc0"]
    out["dMc"] = np.einsum("ka,ikc->iac", T, d["dMc"])
    out["p0"] = np.asarray(p, float).copy()
    return out


def design_mode_case(case: Case, p: np.ndarray, n: int) -> Case:
    """The case of the lowest ``n`` design modes at ``p`` of a case with structural design arrays in a fixed basis.

    ``case.design`` holds Eq. 25-26 in the basis (``structure.design``, docs/conventions.md). The result's
    structure is that basis projected on the modes ``T`` of :func:`design_modes` (its ``Ms = I``, ``Ks =
    diag(omega^2)`` at ``p``, its design arrays ``T^T dKs T`` etc. with ``p0 = p``), its GAFs ``T^T Qs T`` and
    ``T^T Qc`` at the case's reduced frequencies, its sensor rows (and their derivatives in the sensor
    coordinates) the case's times ``T``. Structural damping: with the design's ``zeta``, the modal damping of the
    design modes; else ``T^T Bs T``. The fit is automatic (``aerodynamics.rfa``: the case's method and settings,
    ``auto``; the case's own weight arrays belong to its coordinates and are dropped), the case has no file of its
    own (``path`` None) and its name says where it came from.
    """
    if case.design is None:
        raise ValueError(f"{case.file}: design modes need structural design arrays (structure.design)")
    basis = ModalBasis.from_design(case.design)
    p = np.asarray(p, float)
    T, omega = design_modes(basis, p, n)
    Ms, Ks, Mc = modified_matrices(basis, p)
    Ms_t, Ks_t = T.T @ Ms @ T, T.T @ Ks @ T
    Bs = modal_damping(Ms_t, Ks_t, basis.zeta) if basis.zeta is not None else T.T @ case.Bs @ T
    sensors = [
        dataclasses.replace(
            s,
            modal=np.asarray(s.modal, float) @ T,
            modal_d=None if s.modal_d is None else {c: np.asarray(v, float) @ T for c, v in s.modal_d.items()},
        )
        for s in case.sensors
    ]
    return dataclasses.replace(
        case,
        name=f"{case.name}: the lowest {n} design modes at p = [{', '.join(f'{x:.4g}' for x in p)}]",
        Ms=Ms_t,
        Ks=Ks_t,
        Bs=Bs,
        Mc=T.T @ Mc,
        Qs=np.einsum("ka,jkl,lb->jab", T, case.Qs, T),
        Qc=np.einsum("ka,jkc->jac", T, case.Qc),
        modes=[f"design mode {j + 1} ({w:.4g} rad/s)" for j, w in enumerate(omega)],
        rfa={"method": case.rfa.get("method", "minimum-state"), "auto": True}
        | {k: case.rfa[k] for k in ("weights", "max_iter", "tol", "max_lags") if k in case.rfa},
        weights=None,
        sensors=sensors,
        path=None,
        has_Bs=bool(np.any(Bs)),
        design=_project_design(case.design, T, p),
        design_file=None,
        input_files=[],
    )
