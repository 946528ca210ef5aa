"""The questions a user asks of a case, answered from the core: flutter, margins, sensitivities.

Each function returns the JSON object of the CLI contract (CONVENTIONS.md) together with the
result objects behind it, so scripts, the CLI and the OpenMDAO layer share one path.
"""

from __future__ import annotations

from collections.abc import Callable

from .case import Case
from .errors import CaseError
from .rfa import load_or_fit
from .stability.flutter import FlutterResult, flutter, matched_flutter
from .stability.margins import margin_derivatives, margins
from .stability.sensitivity import flutter_omega_derivatives, flutter_q_derivatives, named
from .statespace import ASEModel, eigen_derivatives

REQUIREMENTS = {"FM": 0.44, "GM": 6.0, "PM": 60.0}  # paper / BENCHMARKS.md section 6: FM, |GM| [dB], |PM| [deg]
MARGIN_KEYS = (("gm_pos", "gm_pos_db"), ("gm_neg", "gm_neg_db"), ("pm_pos", "pm_pos_deg"), ("pm_neg", "pm_neg_deg"))


def model_of(case: Case, warn: Callable[[str], None] | None = None) -> ASEModel:
    """The case's ASE model with its stored RFA (or a new in-memory fit, reported to ``warn``)."""
    return ASEModel.from_case(case, load_or_fit(case, warn))


def require(case: Case, value: float | None, field: str, flag: str) -> float:
    """A positive analysis setting from the command line or the case, else a CaseError."""
    if value is None:
        value = getattr(case, field)
    if value is None:
        raise CaseError(case.file, f"analysis.{field}", f"missing (give it in the case or with {flag})")
    if not value > 0 or value != value or value == float("inf"):
        raise CaseError(case.file, f"analysis.{field}", f"must be positive and finite, got {value}")
    return float(value)


def flutter_of(
    model: ASEModel, q_max: float, density: float | None = None, progress: Callable[[int, int], None] | None = None
) -> FlutterResult:
    """Flutter at the case's V, or the matched point at ``density``."""
    if density is not None:
        return matched_flutter(model, density, q_max)
    return flutter(model, q_max, progress=progress)


def sensitivities(model: ASEModel, q_max: float, q_design: float | None) -> dict:
    """Analytic derivatives of q_f, omega_f and every margin (CONVENTIONS.md ``sensitivities``).

    One eigen-triplet per critical point (the flutter point, and each margin's critical root)
    gives the derivatives with respect to every variable at once.
    """
    fr = flutter(model, q_max)
    out: dict = {"q_f": fr.q_f, "omega_f": fr.omega_f, "d": {}}
    if fr.critical is not None and fr.q_f:
        c = fr.critical
        d = eigen_derivatives(fr.pencil, fr.q_f, fr.G, c.lam, c.x, c.y)
        out["d"]["q_f"] = named(flutter_q_derivatives(d), model)
        out["d"]["omega_f"] = named(flutter_omega_derivatives(d), model)
    if q_design is not None and model.G.size:
        mr = margins(model, q_design, pencil=fr.pencil)
        out["q_design"] = q_design
        for lp in mr.loops:
            for key, name in MARGIN_KEYS:
                dm = margin_derivatives(mr, lp, key)
                if dm is not None:
                    out["d"][f"{name}[{lp.i},{lp.j}]"] = named(dm, model)
    return out
