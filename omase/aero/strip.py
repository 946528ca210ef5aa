"""Strip-theory generalized aerodynamic forces of a beam wing (Theodorsen per strip).

Each spanwise station is a typical section (``omase.aero.theodorsen``) with plunge ``h = -w``
(Theodorsen's h is positive down) and pitch ``alpha = phi`` about the elastic axis. The modal
matrices are ``Q = int T(y)^T Q_section(k) T(y) dy`` with ``T`` mapping modal coordinates to
``(h/b, alpha)``, integrated over each element with Gauss points and the element's own shape
functions, so the result is consistent with the finite-element modes.
"""

from __future__ import annotations

import numpy as np

from ..structure.beam import Beam, interpolate
from .theodorsen import section_gaf

GAUSS = (np.array([-np.sqrt(3 / 5), 0.0, np.sqrt(3 / 5)]), np.array([5 / 9, 8 / 9, 5 / 9]))


def strip_gaf(beam: Beam, phi: np.ndarray, k: np.ndarray, b: float, a: float) -> np.ndarray:
    """Generalized aerodynamic matrices ``Q(ik)`` (nk, n, n) of the modes ``phi`` (n_dof, n).

    ``b`` is the (uniform) semichord, also the reference length of k; ``a`` the elastic axis in
    semichords from mid-chord. Sign convention of docs/conventions.md (``-q Q xi`` is the force).
    """
    k = np.atleast_1d(np.asarray(k, float))
    Qsec = section_gaf(k, b, a)  # per unit span, coordinates (h/b, alpha)
    n = phi.shape[1]
    Q = np.zeros((k.size, n, n), complex)
    xg, wg = GAUSS
    for e in range(beam.n_el):
        y0, y1 = beam.y[e], beam.y[e + 1]
        for xi, wi in zip(xg, wg):
            y = 0.5 * (y0 + y1) + 0.5 * (y1 - y0) * xi
            it = interpolate(beam, phi, y)
            T = np.vstack([-it["z"] / b, it["twist"]])  # (2, n)
            Q += 0.5 * (y1 - y0) * wi * np.einsum("ai,kab,bj->kij", T, Qsec, T)
    return Q
