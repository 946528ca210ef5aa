"""The exact check of the AFW-like study points: state-space answers beside the frequency-domain ones.

Every point a study reports (the start law, each step of the flutter-only path, each final design) is
analysed on the state-space model, checked against the exact solution of the tabulated doublet-lattice
Q(ik) (``omase.verification``) and, when the check fails, the approximation is refitted at that point
(``omase.autofit.auto_fit`` with the point among its conditions) and the point analysed again. The refits
are kept, so each report says which fit every number comes from. Final designs are written to
``designs/<study>.json`` in the report folder; ``design.py`` gathers them into ``designs.json``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from omase.analysis import design_record
from omase.autofit import Condition, auto_fit
from omase.case import write_atomic_text
from omase.fits import fit_settings, load_or_fit, stamp
from omase.stability.flutter import flutter
from omase.stability.margins import margins
from omase.statespace import ASEModel
from omase.verification import tolerance_of, unverified, verify

# False under `omase design --no-verify` / a study's --no-verify (the environment carries it to the workers).
VERIFY = os.environ.get("OMASE_VERIFY", "1") != "0"


class CheckedModel:
    """The case's model whose fit is refitted wherever a point fails the exact check."""

    def __init__(self, case, verify: bool | None = None):
        self.case = case
        self.rfa = load_or_fit(case)
        self.refits: list[str] = []
        self.tol = tolerance_of(case)
        self.verify = VERIFY if verify is None else verify

    def model(self, G: np.ndarray | None = None, **structure) -> ASEModel:
        m = ASEModel.from_case(self.case, self.rfa)
        return m.with_(G=np.asarray(self.case.G if G is None else G, float), **structure)

    def analyse(self, G: np.ndarray, loops=None, q_design=None, label: str = "", **structure):
        """``(model, flutter, margins, verification)`` at gains G (and structure); refitted once if the check fails."""
        for attempt in range(2):
            m = self.model(G, **structure)
            fr = flutter(m, self.case.q_max)
            qd = self.case.q_design if q_design is None else q_design
            mr = margins(m, qd, loops=loops) if qd is not None else None
            if not self.verify:
                return m, fr, mr, unverified("not verified (--no-verify)", self.tol)
            v = verify(m, fr, mr, self.tol, q_unit="psi")
            if v.ok or attempt == 1:
                return m, fr, mr, v
            cond = Condition(
                label or "study point", np.asarray(G, float), self.case.q_max, None, qd, loops=loops, **structure
            )
            new, rep = auto_fit(self.case, extra=[cond], own=False)
            self.rfa = stamp(self.case, new, fit_settings(self.case, True))
            self.refits.append(
                f"{label or 'a point'}: {v.problems[0]} -> refitted ({new.lags.size} lags, weighted at k = "
                + ", ".join(f"{k:.3g}" for k in rep.critical_k)
                + ("" if rep.met else "; the tolerance is not met everywhere")
                + ")"
            )
        raise AssertionError("unreachable")


def fmt(v, spec: str = ".4f") -> str:
    return "none" if v is None else format(v, spec)


def side_by_side(fr, v) -> str:
    """``q_f [exact q_f]`` for a table cell."""
    return f"{fmt(fr.q_f)} [{fmt(v.q_f_exact)}]"


def write_designs(out: Path, study: str, records: list[dict]) -> Path:
    """This study's final designs, for ``designs.json``."""
    path = Path(out) / "designs" / f"{study}.json"
    write_atomic_text(path, json.dumps(records, indent=1, default=_num) + "\n")
    return path


def record(study: str, design: str, m, fr, mr, v, q_design: float | None = None, **extra) -> dict:
    """A designs.json entry judged by the rule of ``omase analyse`` (psi, the case's q_max)."""
    return design_record(study, design, m, fr, mr, v, fr.q_max, "psi", q_design=q_design, **extra)


def _num(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))


def instability_text(rec: dict) -> str:
    """The lowest instability of a design record in words: kind and q, exact first, the state space beside."""
    li = rec["lowest_instability"]
    if li["q_exact"] is None and li["q"] is None:
        return "none below q_max"
    ex = "none" if li["q_exact"] is None else f"{li['kind_exact']} at {li['q_exact']:.3f} psi"
    ss = "none" if li["q"] is None else f"{li['kind']} at {li['q']:.3f}"
    return f"{ex} (exact; state space {ss})"


def instability_cell(rec: dict) -> str:
    """A table cell: the exact lowest instability and its kind, the state-space q in brackets."""
    li = rec["lowest_instability"]
    q, qx = li["q"], li["q_exact"]
    kind = li["kind_exact"] or li["kind"] or ""
    f = "none" if qx is None else f"{qx:.3f}"
    g = "none" if q is None else f"{q:.3f}"
    return f"{f} ({kind}) [{g}]" if kind else f"{f} [{g}]"


def verdict_cell(rec: dict) -> str:
    """'yes', or 'NO' with the first reason (the rule of omase analyse)."""
    return "yes" if rec["cleared"] else "NO: " + (rec["reasons"][0] if rec["reasons"] else "")
