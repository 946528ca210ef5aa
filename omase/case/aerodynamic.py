"""The ``aerodynamics`` section: the tabulated reduced frequencies and Qs, and the fit settings ``rfa``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaseError, short
from .fields import check_keys, checked_array, path_text, real_list, real_number
from .files import load_npz
from .model import MANUAL_RFA_KEYS, MAX_LAGS_LIMIT, RFA_METHODS


def read_aerodynamics(file: str, ydir: Path, top: dict, path: Path, st: dict, n: int) -> dict[str, Any]:
    """``aerodynamics``: the reduced frequencies k, Qs, and the fit settings ``rfa``."""
    ae = check_keys(file, "aerodynamics", top["aerodynamics"], "aerodynamics")
    afile, adata = load_npz(file, ydir, ae["npz"], "aerodynamics.npz")
    for key in ("k", "Qs"):
        if key not in adata:
            raise CaseError(afile, key, "missing")
    k = checked_array(afile, "k", adata["k"], (None,))
    nk = k.size
    if nk < 2:
        raise CaseError(afile, "k", f"need at least 2 reduced frequencies, got {nk}")
    if np.any(k < 0):
        raise CaseError(afile, "k", "reduced frequencies must be non-negative")
    if np.any(np.diff(k) <= 0):
        raise CaseError(afile, "k", "reduced frequencies must be strictly increasing")
    Qs = checked_array(afile, "Qs", adata["Qs"], (nk, n, n), real=False)

    rfa = ae.get("rfa", {}) or {}
    rfa = check_keys(file, "aerodynamics.rfa", rfa, "aerodynamics.rfa")
    _validate_rfa(file, rfa)
    if "fit" in rfa:
        path_text(file, "aerodynamics.rfa.fit", rfa["fit"])
        reads = {path.name, Path(st["npz"]).name, Path(ae["npz"]).name} | (
            {Path(st["design"]).name} if "design" in st else set()
        )
        if rfa["fit"] in reads:
            raise CaseError(file, "aerodynamics.rfa.fit", f"{short(rfa['fit'])} is a file the case reads; name another")
    if k[0] != 0.0:
        raise CaseError(afile, "k", "the rational function fit needs k = 0 (steady) as the first reduced frequency")
    return {"ae": ae, "afile": afile, "adata": adata, "k": k, "Qs": Qs, "rfa": rfa}


def _validate_rfa(file: str, rfa: dict) -> None:
    method = rfa.get("method", "minimum-state")
    if method not in RFA_METHODS:
        raise CaseError(
            file, "aerodynamics.rfa.method", f"expected one of {', '.join(RFA_METHODS)}, got {short(method)}"
        )
    if "lags" in rfa:
        lags = rfa["lags"]
        real_list(file, "aerodynamics.rfa.lags", lags)
        if not lags:
            raise CaseError(file, "aerodynamics.rfa.lags", "expected at least one lag root")
        if any(float(g) <= 0 for g in lags):
            raise CaseError(file, "aerodynamics.rfa.lags", "lag roots are given as -R and must be positive")
        if len(set(float(g) for g in lags)) != len(lags):
            raise CaseError(file, "aerodynamics.rfa.lags", "lag roots must be distinct")
    for key in ("n_lags", "max_iter"):
        v = rfa.get(key, 1)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise CaseError(file, f"aerodynamics.rfa.{key}", f"expected a positive integer, got {short(v)}")
    if rfa.get("n_lags", 1) > MAX_LAGS_LIMIT or len(rfa.get("lags", [])) > MAX_LAGS_LIMIT:
        raise CaseError(file, "aerodynamics.rfa.n_lags", f"at most {MAX_LAGS_LIMIT} lag roots")
    if rfa.get("max_iter", 1) > 10000:
        raise CaseError(file, "aerodynamics.rfa.max_iter", f"at most 10000 iterations, got {rfa['max_iter']}")
    if "auto" in rfa and not isinstance(rfa["auto"], bool):
        raise CaseError(file, "aerodynamics.rfa.auto", f"expected true or false, got {short(rfa['auto'])}")
    if rfa.get("auto") is True:
        fixed = [k for k in MANUAL_RFA_KEYS if k in rfa]
        if fixed:
            raise CaseError(
                file,
                f"aerodynamics.rfa.{fixed[0]}",
                "fixes the fit, but auto: true lets omase choose it (set auto: false)",
            )
    if "max_lags" in rfa:
        v = rfa["max_lags"]
        if isinstance(v, bool) or not isinstance(v, int) or not 2 <= v <= MAX_LAGS_LIMIT:
            raise CaseError(
                file, "aerodynamics.rfa.max_lags", f"expected an integer in 2..{MAX_LAGS_LIMIT}, got {short(v)}"
            )
    if "weights" in rfa and rfa["weights"] not in ("normalised", "uniform", "user"):
        raise CaseError(
            file, "aerodynamics.rfa.weights", f"expected normalised, uniform or user, got {short(rfa['weights'])}"
        )
    if "exact_k" in rfa:
        real_list(file, "aerodynamics.rfa.exact_k", rfa["exact_k"])
        if any(float(x) <= 0 for x in rfa["exact_k"]):
            raise CaseError(file, "aerodynamics.rfa.exact_k", "must be positive (k = 0 is always fitted exactly)")
    if "tol" in rfa:
        real_number(file, "aerodynamics.rfa.tol", rfa["tol"], positive=True)
    if "k_max" in rfa:
        real_number(file, "aerodynamics.rfa.k_max", rfa["k_max"], positive=True)
    if "fit" in rfa:
        name = rfa["fit"]
        # The stored fit is an output: a plain file name beside the case, never a path elsewhere.
        if not isinstance(name, str) or not name or Path(name).name != name or not name.endswith(".npz"):
            raise CaseError(
                file, "aerodynamics.rfa.fit", f"expected a file name ending in .npz beside the case, got {short(name)}"
            )
