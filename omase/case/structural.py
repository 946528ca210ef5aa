"""The ``structure`` section: Ms, Ks, Bs (a structure: symmetric, Ms positive definite), the structural design
arrays of Eq. 25-26, and the control-surface columns Mc, Qc."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaseError
from ..structure.modification import modal_damping
from .fields import check_keys, checked_array
from .files import load_npz


def read_structure(file: str, ydir: Path, top: dict) -> dict[str, Any]:
    """``structure``: Ms, Ks (checked as a structure), Bs, the design arrays and the mode names."""
    st = check_keys(file, "structure", top["structure"], "structure")
    sfile, sdata = load_npz(file, ydir, st["npz"], "structure.npz")
    for key in ("Ms", "Ks"):
        if key not in sdata:
            raise CaseError(sfile, key, "missing")
    unknown = [k for k in sdata if k not in ("Ms", "Ks", "Bs", "Mc")]
    # A shared structure/aerodynamics NPZ may hold the aerodynamic arrays too.
    unknown = [k for k in unknown if k not in ("k", "Qs", "Qc", "W")]
    if unknown:
        raise CaseError(sfile, unknown[0], "unknown array (allowed: Ms, Ks, Bs, Mc)")
    Ms = checked_array(sfile, "Ms", sdata["Ms"], (None, None))
    n = Ms.shape[0]
    if Ms.shape != (n, n) or n == 0:
        raise CaseError(sfile, "Ms", f"expected a square (n, n) matrix, got {Ms.shape}")
    Ks = checked_array(sfile, "Ks", sdata["Ks"], (n, n))
    _structural(sfile, Ms, Ks)
    has_Bs = "Bs" in sdata
    Bs = checked_array(sfile, "Bs", sdata["Bs"], (n, n)) if has_Bs else np.zeros((n, n))
    design, design_file = None, None
    if "design" in st:
        design_file = st["design"]
        dfile, ddata = load_npz(file, ydir, design_file, "structure.design")
        design = design_arrays(dfile, ddata, n, None)
    modes = st.get("modes")
    if modes is not None:
        if not isinstance(modes, list) or not all(isinstance(m, str) for m in modes):
            raise CaseError(file, "structure.modes", "expected a list of names")
        if len(modes) != n:
            raise CaseError(file, "structure.modes", f"expected {n} names (one per mode), got {len(modes)}")
    return {
        "st": st,
        "sfile": sfile,
        "sdata": sdata,
        "Ms": Ms,
        "Ks": Ks,
        "Bs": Bs,
        "has_Bs": has_Bs,
        "design": design,
        "design_file": design_file,
        "modes": modes,
    }


def _structural(file: str, Ms: np.ndarray, Ks: np.ndarray) -> None:
    """Ms symmetric positive definite, Ks symmetric positive semidefinite (to a relative 1e-8)."""
    for name, A in (("Ms", Ms), ("Ks", Ks)):
        scale = max(float(np.max(np.abs(A))), 1e-300)
        asym = float(np.max(np.abs(A - A.T)))
        if asym > 1e-8 * scale:
            raise CaseError(
                file, name, f"not symmetric (largest |{name} - {name}^T| = {asym:.3g}, entries up to {scale:.3g})"
            )
    try:
        np.linalg.cholesky(0.5 * (Ms + Ms.T))
    except np.linalg.LinAlgError:
        raise CaseError(file, "Ms", "not positive definite: every generalized mass must be positive") from None
    w = np.linalg.eigvalsh(0.5 * (Ks + Ks.T))
    if w.size and w.min() < -1e-8 * max(abs(w).max(), 1e-300):
        raise CaseError(file, "Ks", f"not positive semidefinite (eigenvalue {w.min():.3g}): a stiffness is negative")


DESIGN_ARRAYS = ("names", "Ms0", "Ks0", "Mc0", "dMs", "dKs", "dMc")
# The case's design point, bounds, structural mass, and modal damping that follows the structure.
DESIGN_OPTIONAL = ("p0", "lower", "upper", "mass0", "dmass", "zeta")


def design_arrays(file: str, data: dict, n: int, nc: int | None) -> dict[str, np.ndarray]:
    """Structural design variables in a fixed modal basis: ``Ks = Ks0 + sum_i p_i dKs[i]`` etc.
    (Eq. 25-26); ``names`` (nv,), ``Ms0, Ks0`` (n, n), ``Mc0`` (n, nc), ``dMs, dKs`` (nv, n, n),
    ``dMc`` (nv, n, nc). Optional: ``p0`` (nv,), the case's design point (default: every variable 1),
    ``lower, upper`` (nv,) its bounds (``lower <= p0 <= upper``), ``mass0`` and ``dmass`` (nv,), the structural
    mass ``mass0 + p . dmass`` (for a mass penalty), ``zeta`` (scalar, 0..1) modal damping of the current modes
    (``Bs`` follows the structure, :func:`omase.structure.modification.modal_damping`). At ``p0`` the matrices are
    the case's own (``Bs`` too, with ``zeta``)."""
    for key in DESIGN_ARRAYS:
        if key not in data:
            raise CaseError(file, key, "missing")
    unknown = [k for k in data if k not in DESIGN_ARRAYS + DESIGN_OPTIONAL]
    if unknown:
        raise CaseError(file, unknown[0], f"unknown array (allowed: {', '.join(DESIGN_ARRAYS + DESIGN_OPTIONAL)})")
    names = [str(x) for x in np.atleast_1d(data["names"])]
    nv = len(names)
    out: dict[str, Any] = {"names": np.array(names)}
    ncol = data["Mc0"].shape[1] if np.ndim(data["Mc0"]) == 2 else None
    for key, shape in (
        ("Ms0", (n, n)),
        ("Ks0", (n, n)),
        ("Mc0", (n, ncol)),
        ("dMs", (nv, n, n)),
        ("dKs", (nv, n, n)),
        ("dMc", (nv, n, ncol)),
    ):
        out[key] = checked_array(file, key, data[key], shape)
    for key, shape in (
        ("p0", (nv,)),
        ("lower", (nv,)),
        ("upper", (nv,)),
        ("mass0", ()),
        ("dmass", (nv,)),
        ("zeta", ()),
    ):
        if key in data:
            out[key] = checked_array(file, key, data[key], shape)
    if "zeta" in out and not 0.0 <= float(out["zeta"]) < 1.0:
        raise CaseError(file, "zeta", f"modal damping ratio {float(out['zeta']):g}: expected 0 <= zeta < 1")
    p0 = out.get("p0", np.ones(nv))
    lo, hi = out.get("lower", np.full(nv, -np.inf)), out.get("upper", np.full(nv, np.inf))
    bad = np.flatnonzero(~((lo <= p0) & (p0 <= hi)))
    if bad.size:
        i = int(bad[0])
        raise CaseError(
            file, "p0", f"{names[i]} = {p0[i]:g} outside its bounds [{lo[i]:g}, {hi[i]:g}] (lower <= p0 <= upper)"
        )
    if ("mass0" in out) != ("dmass" in out):
        raise CaseError(file, "dmass" if "mass0" in out else "mass0", "missing (mass0 and dmass come together)")
    return out


def design_point(design: dict) -> np.ndarray:
    """The case's structural design point ``p0`` (every variable 1 unless the design arrays give it)."""
    return np.asarray(design.get("p0", np.ones(len(design["names"]))), float)


def surface_arrays(s: dict, a: dict, nc: int, ydir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Mc, Qc (one column per surface) and the fit weights W; the design arrays at p0 against Ms, Ks, Mc (and Bs)."""
    sfile, sdata, afile, adata = s["sfile"], s["sdata"], a["afile"], a["adata"]
    n, nk = s["Ms"].shape[0], a["k"].size
    if "Mc" in sdata:
        Mc = checked_array(sfile, "Mc", sdata["Mc"], (n, nc))
    elif nc:
        raise CaseError(sfile, "Mc", f"missing (the case has {nc} control surfaces)")
    else:
        Mc = np.zeros((n, 0))
    if "Qc" in adata:
        Qc = checked_array(afile, "Qc", adata["Qc"], (nk, n, nc), real=False)
    elif nc:
        raise CaseError(afile, "Qc", f"missing (the case has {nc} control surfaces)")
    else:
        Qc = np.zeros((nk, n, 0), dtype=complex)
    weights = None
    if "W" in adata:
        weights = checked_array(afile, "W", adata["W"], (nk, n, n + nc))
        if np.any(weights < 0):
            raise CaseError(afile, "W", "RFA weights must be non-negative")
    design, design_file = s["design"], s["design_file"]
    if design is not None:
        p0 = design_point(design)
        for key, mat in (("Ms", s["Ms"]), ("Ks", s["Ks"]), ("Mc", Mc)):
            at_one = design[f"{key}0"] + np.tensordot(p0, design[f"d{key}"], axes=1)
            scale = max(float(np.abs(mat).max()), 1.0) if mat.size else 1.0
            if at_one.shape != mat.shape or not np.allclose(at_one, mat, rtol=1e-9, atol=1e-12 * scale):
                raise CaseError(
                    str(ydir / design_file),
                    f"{key}0, d{key}",
                    f"at p = p0 (default 1) the design matrices must give the case's {key}",
                )
        if "zeta" in design:
            Bs = modal_damping(s["Ms"], s["Ks"], float(design["zeta"]))
            scale = max(float(np.abs(Bs).max()), 1e-300)
            if not np.allclose(Bs, s["Bs"], rtol=1e-9, atol=1e-9 * scale):
                raise CaseError(str(ydir / design_file), "zeta", "at p = p0 its modal damping must give the case's Bs")
    if a["rfa"].get("weights") == "user" and weights is None:
        raise CaseError(afile, "W", "missing (aerodynamics.rfa.weights is 'user')")
    return Mc, Qc, weights
