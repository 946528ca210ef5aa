"""`omase fit`: the rational approximation of a case, stored beside it."""

from __future__ import annotations

import json
from pathlib import Path

from .common import EXIT_NOT_CLEARED, eprint, load


def cmd_fit(args) -> int:
    import numpy as np

    from ..fits import fit_case, is_auto, save_fit, stored_fit_path
    from ..outputs import case_files, target
    from ..plots import rfa_fit

    case = load(args.case)
    fit_path = stored_fit_path(case)
    protected = [p for p in case_files(case)]
    target(fit_path, "aerodynamics.rfa.fit", protected)
    png = target(Path(args.png) if args.png else fit_path.with_suffix(".png"), "--png", protected + [fit_path])
    auto = True if args.auto else (False if args.manual else is_auto(case))

    def progress(n_lags, k_top, ok):
        if not args.json:
            eprint(f"omase fit: {n_lags} lags, k <= {k_top:.4g}: {'verified' if ok else 'not within tolerance'}")

    rfa = fit_case(case, auto=auto, progress=progress)
    path = save_fit(case, rfa)
    Q = np.concatenate([case.Qs, case.Qc], axis=2)
    names = (case.modes or [f"mode {i}" for i in range(case.n)]) + list(case.surfaces)
    prov = json.loads(rfa.provenance) if rfa.provenance else {}
    rfa_fit(case.k, Q, rfa, png, names, critical_k=prov.get("critical_k"))
    if args.json:
        print(json.dumps(_fit_json(rfa, prov, path, png)))
        return 0 if not prov or prov.get("met") else EXIT_NOT_CLEARED
    _print_fit(case, rfa, prov, Q, names)
    print(f"  stored: {path}\n  picture: {png}")
    if prov and not prov["met"]:
        eprint(
            "omase: warning: the automatic fit did not meet the tolerance; "
            "raise aerodynamics.rfa.max_lags or the tolerance"
        )
        return EXIT_NOT_CLEARED
    return 0


def _fit_json(rfa, prov: dict, path, png) -> dict:
    """The JSON of ``omase fit --json`` (docs/conventions.md)."""
    return {
        "method": rfa.method,
        "auto": bool(prov.get("auto", False)),
        "lags": rfa.lags.tolist(),
        "n_states": rfa.n_states,
        "iterations": rfa.iterations,
        "weighted_error": float(rfa.history[-1]),
        "error": rfa.error.tolist(),
        "fit": str(path),
        "png": str(png),
        "verified": prov.get("met") if prov else None,
        "critical_k": prov.get("critical_k"),
        "tolerance": prov.get("tolerance"),
        "conditions": prov.get("conditions"),
    }


def _print_fit(case, rfa, prov: dict, Q, names: list[str]) -> None:
    """The fit as a person reads it: lags, how it was chosen and verified, the error of every term."""
    import numpy as np

    print(
        f"{case.name}: {rfa.method} fit, lags {', '.join(f'{g:.4g}' for g in rfa.lags)} "
        f"({rfa.n_states} aerodynamic states), {rfa.iterations} iterations"
    )
    if prov:
        ch = prov["chosen"]
        print(
            f"  automatic: fitted for k <= {ch['k_max']:.4g}, exact at k = 0"
            + (
                ", slopes of the rigid-body columns exact at k = 0"
                if np.any(np.max(np.abs(case.Ks), axis=0) == 0)
                else ""
            )
            + ", weighted points at the critical reduced frequencies "
            + ", ".join(f"{k:.4g}" for k in prov["critical_k"])
        )
        conds = "; ".join(c["label"] for c in prov["conditions"])
        tol = prov["tolerance"]
        if prov["met"]:
            print(
                f"  verified against the exact solution ({conds}): q_f, omega_f within {100 * tol['q_f']:g} %, margins "
                f"within {tol['gm_db']:g} dB / {tol['pm_deg']:g} deg, nothing missed "
                f"({len(prov['tried'])} fit(s) tried)"
            )
        else:
            print(
                f"  NOT within the tolerance after {len(prov['tried'])} fits "
                f"(up to {max(t['n_lags'] for t in prov['tried'])} lags); the best one is stored:"
            )
            for p in prov["problems"][:8]:
                print(f"    {p}")
    else:
        print(
            f"  manual: weighted error {rfa.history[0]:.4e} -> {rfa.history[-1]:.4e}; exact at k = 0"
            + (f" and k = {', '.join(f'{x:g}' for x in rfa.exact_k)}" if rfa.exact_k.size else "")
            + " (not verified: `omase flutter` and `omase margins` check it)"
        )
    print(
        "  error per term, max_k |Q~ - Q| / max_k |Q| over the fitted range "
        "(rows: modes, columns: modes then surfaces):"
    )
    w = max(len(nm) for nm in names)
    print("  " + " " * w + "".join(f" {nm[:10]:>10}" for nm in names))
    for i in range(case.n):
        print("  " + f"{names[i]:<{w}}" + "".join(f" {rfa.error[i, j]:>10.3%}" for j in range(Q.shape[2])))
