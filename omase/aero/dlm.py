"""Doublet-lattice generalized aerodynamic forces through PanelAero (extra ``dlm``).

- Mesh: trapezoidal half wings in x (aft), y (span), z (up) with panels defined left to right and
  normals +z (PanelAero's orientation), control-surface hinge lines on panel boundaries.
- PanelAero: ``Qjj`` maps the normalwash at the 3/4-chord points to the pressure coefficients at the
  1/4-chord points, ``Delta_cp = Qjj w``, with ``w = -(dz/dx + i k z)`` and k = omega/V in 1/length
  (omase's reduced k divided by the semichord b).
- Symmetry: PanelAero's own xz-symmetry is wrong for unsteady flow (docs/libraries.md), so the half wing is
  mirrored explicitly (left panels also left to right, normals +z) and ``Q_RR + Q_RL`` (symmetric) or
  ``Q_RR - Q_RL`` (antisymmetric) taken.
- Generalized forces: panel force ``q Delta_cp A N`` at the 1/4-chord point; the omase matrix is
  ``Q_ij = -sum_p z_i(l_p) A_p N_z,p Delta_cp_p(mode j)`` (the aerodynamic force is ``-q Q xi``).
- GAFs are cached on disk by a hash of every input; the pressure influence matrix of each k (the grid, Mach and k
  alone) in memory and on disk, so a new set of modes on the same wing costs no new PanelAero solve.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..case import save_npz_atomic
from ..errors import CaseError


def _panelaero():
    try:
        state = np.geterr()
        from panelaero import DLM
    except ImportError:
        raise CaseError("panelaero", "", "not installed: doublet-lattice GAFs need pip install 'omase[dlm]'") from None
    finally:
        np.seterr(**state)  # importing panelaero.DLM silences numpy errors process-wide (docs/libraries.md)
    return DLM


def trapezoid_grid(
    span: float,
    c_root: float,
    c_tip: float,
    x_le_tip: float,
    nx: int,
    ny: int,
    x_le_root: float = 0.0,
    y_root: float = 0.0,
    hinges: list[float] | None = None,
) -> dict:
    """Right half wing (y >= y_root), panels ordered spanwise strip by strip, chordwise LE to TE.

    ``hinges`` are chord fractions that must be panel boundaries (control-surface hinge lines):
    the chordwise divisions are uniform between them.
    """
    fr = [0.0] + sorted(hinges or []) + [1.0]
    per = max(1, nx // (len(fr) - 1))
    xi = np.unique(np.concatenate([np.linspace(a, b, per + 1) for a, b in zip(fr[:-1], fr[1:])]))
    eta = np.linspace(0.0, 1.0, ny + 1)
    P1, P3, pj, pl, pk, A, L = [], [], [], [], [], [], []
    for j in range(ny):
        ya, yb = y_root + span * eta[j], y_root + span * eta[j + 1]
        ym = 0.5 * (ya + yb)

        def le(y):
            return x_le_root + (x_le_tip - x_le_root) * (y - y_root) / span

        def ch(y):
            return c_root + (c_tip - c_root) * (y - y_root) / span

        for i in range(xi.size - 1):
            fa, fb = xi[i], xi[i + 1]
            xa_in, xb_in = le(ya) + fa * ch(ya), le(ya) + fb * ch(ya)
            xa_out, xb_out = le(yb) + fa * ch(yb), le(yb) + fb * ch(yb)
            q_in, q_out = xa_in + 0.25 * (xb_in - xa_in), xa_out + 0.25 * (xb_out - xa_out)
            P1.append([q_in, ya, 0.0])
            P3.append([q_out, yb, 0.0])
            cm = 0.5 * ((xb_in - xa_in) + (xb_out - xa_out))
            xm = 0.5 * (xa_in + xa_out)
            pl.append([xm + 0.25 * cm, ym, 0.0])
            pj.append([xm + 0.75 * cm, ym, 0.0])
            pk.append([xm + 0.5 * cm, ym, 0.0])
            A.append(cm * (yb - ya))
            L.append(cm)
    n = len(A)
    return {
        "n": n,
        "offset_P1": np.array(P1),
        "offset_P3": np.array(P3),
        "offset_j": np.array(pj),
        "offset_l": np.array(pl),
        "offset_k": np.array(pk),
        "A": np.array(A),
        "l": np.array(L),
        "N": np.tile([0.0, 0.0, 1.0], (n, 1)),
    }


def mirrored(grid: dict) -> dict:
    """Right half plus its mirror image (panel p + n mirrors panel p), every panel left to right."""
    left = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in grid.items()}
    for key in ("offset_j", "offset_l", "offset_k"):
        left[key][:, 1] *= -1
    # Left to right on the left wing: the mirrored outboard end becomes P1.
    left["offset_P1"], left["offset_P3"] = grid["offset_P3"].copy(), grid["offset_P1"].copy()
    left["offset_P1"][:, 1] *= -1
    left["offset_P3"][:, 1] *= -1
    full = {k: (np.concatenate([grid[k], left[k]]) if isinstance(grid[k], np.ndarray) else grid[k]) for k in grid}
    full["n"] = 2 * grid["n"]
    return full


ModeFunction = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # points (p, 3) -> z, dz/dx (p, m)


def _hash(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        a = np.ascontiguousarray(np.asarray(p))
        h.update(a.tobytes())
        h.update(str(a.shape).encode())
    return h.hexdigest()[:24]


def dlm_gaf(
    grid: dict,
    modes: ModeFunction,
    k: np.ndarray,
    b: float,
    mach: float,
    symmetric: bool,
    cache_dir: str | os.PathLike | None = None,
) -> np.ndarray:
    """``Q(ik)`` (nk, m, m) of the modes on a half-wing grid, mirrored (symmetric or antisymmetric motion).

    ``k`` is omase's reduced frequency ``omega b / V``; ``modes(points)`` gives the deflection up and its
    chordwise slope of every mode at the points.
    """
    k = np.atleast_1d(np.asarray(k, float))
    zj, sj = modes(grid["offset_j"])
    zl, _ = modes(grid["offset_l"])
    key = _hash(
        grid["offset_j"],
        grid["offset_l"],
        grid["offset_P1"],
        grid["offset_P3"],
        grid["A"],
        zj,
        sj,
        zl,
        k,
        [b, mach, float(symmetric)],
    )
    path = Path(cache_dir) / f"dlm-{key}.npz" if cache_dir is not None else None
    if path is not None and path.is_file():
        with np.load(path) as d:
            return d["Q"]
    sign = 1.0 if symmetric else -1.0
    weight = (grid["A"] * grid["N"][:, 2])[:, None] * zl  # (n, m)
    Q = np.zeros((k.size, zj.shape[1], zj.shape[1]), complex)
    for i, kk in enumerate(k):
        Qh = pressure_influence(grid, mach, kk / b, sign, cache_dir)
        w = -(sj + 1j * (kk / b) * zj)  # normalwash (n, m)
        Q[i] = -(weight.T @ (Qh @ w))
    if path is not None:
        save_npz_atomic(path, Q=Q)
    return Q


_AIC: dict[str, np.ndarray] = {}  # this process's pressure influence matrices by key, oldest first
_AIC_MAX = 64  # entries kept in memory (a 120-panel half wing: 0.23 MB each)


def forget_pressure_influence() -> None:
    """Empty this process's memory of influence matrices (a timing of a first solve; the disk cache stays)."""
    _AIC.clear()


def pressure_influence(
    grid: dict, mach: float, k_len: float, sign: float, cache_dir: str | os.PathLike | None = None
) -> np.ndarray:
    """``Q_RR + sign Q_RL`` (n, n): PanelAero's ``Qjj`` of the mirrored grid at ``k_len = omega/V`` (1/length), the
    half wing's pressure coefficients from its normalwash with the mirror image moving with it (sign +1) or against
    it (-1). It depends on the grid, the Mach number and k only, not on the modes, so every structural design of one
    wing shares it: kept in memory and, with ``cache_dir``, on disk beside the GAFs (one ``calc_Qjj`` is most of a
    GAF's cost: 0.1 s for the AFW-like wing's 240 mirrored panels)."""
    arrays = [np.asarray(grid[key]) for key in sorted(grid) if isinstance(grid[key], np.ndarray)]
    key = _hash(*arrays, [mach, k_len, sign])
    if key in _AIC:
        return _AIC[key]
    path = Path(cache_dir) / f"aic-{key}.npz" if cache_dir is not None else None
    if path is not None and path.is_file():
        with np.load(path) as d:
            Qh = d["Qh"]
    else:
        DLM = _panelaero()
        n = grid["n"]
        with np.errstate(all="ignore"):  # PanelAero's kernel divides by zero by design at coincident points
            Qjj = DLM.calc_Qjj(mirrored(grid), mach, k_len)
        Qh = Qjj[:n, :n] + sign * Qjj[:n, n:]
        if path is not None:
            save_npz_atomic(path, Qh=Qh)
    Qh.setflags(write=False)  # shared by every caller
    if len(_AIC) >= _AIC_MAX:
        _AIC.pop(next(iter(_AIC)))
    _AIC[key] = Qh
    return Qh
