"""`omase import-nastran`: a case from a NASTRAN flutter run."""

from __future__ import annotations

import json

from ..errors import CaseError
from .common import eprint, float_option, table


def cmd_import_nastran(args) -> int:
    """Import a SOL 145 run: QHH (OP4), generalized mass/stiffness (f06), Machs and k (deck); fit and verify."""
    import shutil

    from ..case import load_case, save_case
    from ..fits import fit_case, is_auto
    from ..nastran import import_nastran
    from ..outputs import publish_case, staging_folder, target

    out = target(args.output, "-o", [args.deck, args.op4, args.f06])
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise CaseError("-o", "", f"the case to write is a YAML file (its data go beside it); got {args.output}")
    if args.n_lags is not None and not 1 <= args.n_lags <= 30:
        raise CaseError("--n-lags", "", f"expected 1..30 lag roots, got {args.n_lags}")
    if args.k_max is not None:
        float_option(args.k_max, "--k-max")
    case = import_nastran(
        args.deck, args.op4, args.f06, args.mach, units=args.units, velocity=float_option(args.velocity, "--velocity")
    )
    manual = args.n_lags is not None or args.k_max is not None or args.exact_k
    if manual:
        case.rfa = {"method": "minimum-state", "auto": False, "n_lags": args.n_lags or 6, "k_max": args.k_max or 2.0}
        if args.exact_k:
            case.rfa["exact_k"] = list(args.exact_k)
    else:
        case.rfa = {"method": "minimum-state", "auto": True}
    # Validate and fit in a scratch folder first: a failure leaves the user's files as they were.
    tmp = staging_folder(out.parent)
    try:
        staged = save_case(case, tmp / out.name)
        staged_case = load_case(staged)
        rfa = fit_case(staged_case, progress=None)
        from ..fits import save_fit

        save_fit(staged_case, rfa)
        final = publish_case(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    case = load_case(final)
    prov = json.loads(rfa.provenance) if rfa.provenance else {}
    n_rigid = int(sum(1 for v in case.Ks.diagonal() if v == 0.0))
    fit_line = f"{rfa.method}, {rfa.lags.size} lags"
    if prov:
        fit_line += f", automatic (k <= {prov['chosen']['k_max']:.4g}), " + (
            "verified against the exact solution" if prov["met"] else "NOT within the tolerance"
        )
    else:
        fit_line += f", fitted for k <= {case.rfa['k_max']:g} as asked (not verified until analysed)"
    print(f"{case.name}")
    print(
        table(
            [
                ("case", str(final)),
                ("modes", f"{case.n} ({n_rigid} rigid-body)"),
                ("reduced frequencies", f"{case.k.size} ({case.k[0]:g} ... {case.k[-1]:g}), b = {case.b:g}"),
                ("structural damping", "TABDMP1 (SDAMP)" if case.has_Bs else "none (no SDAMP in the case control)"),
                ("RFA", fit_line),
            ]
        )
    )
    if is_auto(case) and prov and not prov["met"]:
        for p in prov["problems"][:5]:
            eprint(f"omase: warning: {p}")
    return 0
