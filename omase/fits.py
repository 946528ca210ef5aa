"""The fit a case uses: stored beside it, fixed by its settings (manual) or automatic (:mod:`omase.autofit`, which
verifies its candidates against the exact solution), with the hashes that keep a stored fit honest.

This dispatcher sits above both the approximation forms (:mod:`omase.rfa`) and the automatic fit, so neither
imports the other's caller (docs/architecture.md).
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from .autofit import MAX_LAGS, auto_fit
from .case import MANUAL_RFA_KEYS, save_npz_atomic
from .errors import CaseError
from .outputs import NAME_MAX
from .rfa import (
    DEFAULT_N_LAGS,
    RFA,
    default_lags,
    fit_minimum_state,
    fit_roger,
    normalised_weights,
    rfa_from_arrays,
    source_hash,
    term_errors,
)


def is_auto(case) -> bool:
    """Whether the case's fit is the automatic one (``aerodynamics.rfa.auto``, default: unless the case fixes
    lags, n_lags, exact_k or k_max, as a case written before the automatic fit does)."""
    spec = case.rfa or {}
    return bool(spec.get("auto", not any(k in spec for k in MANUAL_RFA_KEYS)))


def fit_settings(case, auto: bool | None = None) -> dict:
    """The RFA settings of a case with defaults filled in (what the stored fit records and checks)."""
    spec = case.rfa or {}
    auto = is_auto(case) if auto is None else auto
    common = {
        "method": spec.get("method", "minimum-state"),
        "weights": spec.get("weights", "normalised"),
        "max_iter": int(spec.get("max_iter", 200)),
        "tol": float(spec.get("tol", 1e-9)),
    }
    if auto:
        return {"auto": True, **common, "max_lags": int(spec.get("max_lags", MAX_LAGS))}
    lags = spec.get("lags")
    if lags is None:
        k_top = min(float(spec.get("k_max", case.k[-1])), float(case.k[-1]))
        lags = default_lags(int(spec.get("n_lags", DEFAULT_N_LAGS)), min(1.0, k_top)).tolist()
    return {
        "auto": False,
        **common,
        "k_max": float(spec.get("k_max", case.k[-1])),
        "lags": [float(g) for g in lags],
        "exact_k": [float(x) for x in spec.get("exact_k", [])],
    }


def _case_weights(case, st: dict, Q: np.ndarray) -> np.ndarray:
    if st["weights"] == "user":
        return case.weights
    if st["weights"] == "uniform":
        return np.ones(Q.shape)
    return normalised_weights(Q)


def data_hash(case) -> str:
    """Hash of the tables a fit approximates (k, [Qs Qc], n, user weights)."""
    Q = np.concatenate([case.Qs, case.Qc], axis=2)
    return source_hash(case.k, Q, case.n, {}, case.weights)


def fit_hash(rfa: RFA) -> str:
    """Hash of the fit itself (its arrays, data hash and settings): a stored fit edited by hand is refused."""
    h = hashlib.sha256()
    for name in ("lags", "A0", "A1", "A2", "D", "E", "R"):
        arr = np.ascontiguousarray(getattr(rfa, name), float)
        h.update(name.encode() + str(arr.shape).encode() + arr.tobytes())
    h.update(rfa.method.encode() + str(rfa.n).encode() + rfa.source_hash.encode() + rfa.settings.encode())
    return h.hexdigest()


def fit_manual(case, st: dict) -> RFA:
    """Fit the case's tabulated ``[Qs Qc]`` with exactly the method, lags, range and weights it gives."""
    use = case.k <= st["k_max"] * (1 + 1e-12)  # the fit range (aerodynamics.rfa.k_max)
    k = case.k[use]
    Q = np.concatenate([case.Qs, case.Qc], axis=2)
    W = _case_weights(case, st, Q)
    Qfit = Q[use]
    # Normalised weights are relative to each term's size over the fitted range.
    Wfit = normalised_weights(Qfit) if st["weights"] == "normalised" else W[use]
    ex = np.array(st["exact_k"], float)
    idx = []
    for kk in ex:
        hit = np.flatnonzero(np.isclose(case.k, kk, rtol=1e-12, atol=0.0))
        if hit.size == 0:
            raise CaseError(case.file, "aerodynamics.rfa.exact_k", f"k = {kk} is not a tabulated reduced frequency")
        idx.append(hit[0])
    # Real equations per least-squares problem against its unknowns: Roger fits each term alone (2 + L
    # unknowns), the minimum-state E-step each column (2 n + L unknowns over n rows).
    L, rows = len(st["lags"]), (1 if st["method"] == "roger" else case.n)
    need = 1 + int(np.ceil((2 * rows + L) / (2 * rows)))
    if k.size < need:
        raise CaseError(
            case.file,
            "aerodynamics.rfa.k_max",
            f"k <= {st['k_max']:g} holds {k.size} tabulated reduced frequencies; {L} lags need at least {need} "
            "(raise k_max)",
        )
    Q_exact = Q[idx] if idx else None
    lags = np.array(st["lags"], float)
    if st["method"] == "roger":
        rfa = fit_roger(k, Qfit, case.n, lags, Wfit, ex if ex.size else None, Q_exact)
    else:
        rfa = fit_minimum_state(
            k, Qfit, case.n, lags, Wfit, ex if ex.size else None, Q_exact, max_iter=st["max_iter"], tol=st["tol"]
        )
    rfa.error = term_errors(Qfit, rfa.evaluate(k))
    return rfa


def fit_case(case, auto: bool | None = None, progress=None) -> RFA:
    """The case's fit: the automatic one (:mod:`omase.autofit`) or the manual one its settings fix."""
    st = fit_settings(case, auto)
    if st["auto"]:
        rfa, _ = auto_fit(case, max_lags=st["max_lags"], progress=progress)
    else:
        rfa = fit_manual(case, st)
    return stamp(case, rfa, st)


def stamp(case, rfa: RFA, settings: dict) -> RFA:
    """Record what the fit was made from (data hash), how (settings) and its own hash."""
    rfa.source_hash = data_hash(case)
    rfa.settings = json.dumps(settings, sort_keys=True)
    rfa.fit_hash = fit_hash(rfa)
    return rfa


def stored_fit_path(case):
    """Where the case's fit is stored: ``aerodynamics.rfa.fit`` or ``<case stem>.rfa.npz``, beside the case."""
    name = case.rfa.get("fit")
    if name:
        return case.directory / name
    stem = case.path.stem if case.path is not None else case.name
    name = f"{stem}.rfa.npz"
    if len(name.encode("utf-8", "surrogateescape")) > NAME_MAX:  # the file system's limit on one name
        raise CaseError(
            str(case.path),
            "aerodynamics.rfa.fit",
            f"the fit's default name {stem[:20]}....rfa.npz is longer than "
            f"{NAME_MAX} bytes; name the fit (aerodynamics.rfa.fit) or shorten the case file name",
        )
    return case.directory / name


def save_fit(case, rfa: RFA):
    """Store the fit beside the case (atomically); the case YAML itself is not rewritten."""
    path = stored_fit_path(case)
    save_npz_atomic(path, **rfa.to_arrays())
    return path


def read_fit(case, path) -> RFA:
    """A stored fit, checked: readable, untouched since it was written, made from the case's tables, and made
    with the case's settings when the case fixes them."""
    try:
        with np.load(path, allow_pickle=False) as data:
            rfa = rfa_from_arrays({k: data[k] for k in data.files})
    except Exception:
        raise CaseError(str(path), "", "not a readable RFA fit (rerun `omase fit`)") from None
    if not rfa.fit_hash:
        raise CaseError(
            str(path), "fit_hash", "written by an earlier omase without an integrity hash; rerun `omase fit`"
        )
    if rfa.fit_hash != fit_hash(rfa):
        raise CaseError(str(path), "fit_hash", "the stored fit was changed after it was written; rerun `omase fit`")
    if rfa.source_hash != data_hash(case):
        raise CaseError(
            str(path),
            "source_hash",
            "stored RFA fit does not match the case's Q(ik) tables; rerun `omase fit` to refit",
        )
    if rfa.n != case.n or rfa.A0.shape != (case.n, case.n + case.nc):
        raise CaseError(
            str(path), "A0", f"the stored fit is for {rfa.n} modes, the case has {case.n}; rerun `omase fit`"
        )
    stored = json.loads(rfa.settings) if rfa.settings else {}
    # A manual fit must be the one the case's settings ask for; an automatic fit is verified, so it stands.
    if not is_auto(case) and not stored.get("auto", False):
        if stored != fit_settings(case, False):
            raise CaseError(
                str(path),
                "settings",
                "stored RFA fit was made with other aerodynamics.rfa settings than the case's; rerun `omase fit`",
            )
    return rfa


def load_or_fit(case, warn=None) -> RFA:
    """The case's stored fit if it matches the case's data and settings, else a new fit.

    A stored fit that does not match is an error (the tables or settings changed since
    ``omase fit``), never silently replaced. With no stored fit the case is fitted in memory and
    ``warn`` (a callable taking a message) is told so.
    """
    path = stored_fit_path(case)
    if path.is_file():
        return read_fit(case, path)
    rfa = fit_case(case)
    if warn is not None:
        warn(
            f"{case.file}: no stored RFA fit ({path.name}); fitted in memory "
            f"({rfa.method}, {rfa.lags.size} lags). Run `omase fit` to store it."
        )
    return rfa
