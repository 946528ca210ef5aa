"""What every AFW-like study shares, so that each study script keeps only what is its own.

- **The command line and the case**: ``--out``, ``--no-verify``, the SLSQP iteration limit, the flutter path
  shared within one ``omase design`` run (:func:`parser`, :func:`start`), and the sibling scripts a study builds
  on (:func:`load`: the generator, another study).
- **The design problem**: SLSQP as every study runs it, the clearance requirements, GM_m's KS weight, one
  verified design run (:func:`verified_run`, ``omase.om.optimise_verified``) and what it returns
  (:func:`values`, :func:`counts`, :func:`recorded`), the first-order check's cell and why a run that stopped is
  not optimal (:func:`jump_along_descent`).
- **The exact check and the verified-design table**: every point a study reports (the start law, each step of
  the flutter-only path, each final design) is analysed on the state-space model, checked against the exact
  solution of the tabulated doublet-lattice Q(ik) (``omase.verification``) and, when the check fails, the
  approximation is refitted at that point (``omase.autofit.auto_fit`` with the point among its conditions) and
  the point analysed again (:class:`CheckedModel`). The refits are kept, so each report says which fit every
  number comes from. Final designs are written to ``designs/<study>.json`` in the report folder
  (:func:`write_designs`); ``design.py`` gathers them into ``designs.json``. Table cells: :func:`pair`,
  :func:`margin_cell`, :func:`instability_cell`, :func:`verdict_cell`, :func:`optimality_cell`.
- **Figures and the report**: :func:`subplots`, :func:`save_figure`, :func:`rounds_lines`, :func:`finish`.

SLSQP's ``tol`` is its accuracy on the (scaled) objective: 1e-9 takes J and the active constraints to the
digits the reports print (a looser 1e-4 stopped the minimum-J run where dJ/dG4 = +11 with no bound active).
The design variables and constraints are scaled in ``problem_from_case`` (gains by their bound, margins by
their requirement), so one tolerance serves gains, gauges and filter frequencies. The iteration limit is a
guard, not a stopping rule: a run that reaches it is reported as not converged, with its KKT residual (each
SLSQP iteration here costs about five evaluations of flutter, margins and gradients; 30 per round, with up to
three refits of the fit, and a run that needs more is said to be unconverged rather than called optimal).

A study imports it from its own folder (the folder is appended to ``sys.path``, so nothing installed is
shadowed)::

    sys.path.append(str(Path(__file__).resolve().parent))
    import study_frame as frame
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import openmdao.api as om  # noqa: E402

from omase.analysis import design_record  # noqa: E402
from omase.autofit import Condition, auto_fit  # noqa: E402
from omase.case import load_case  # noqa: E402
from omase.fits import fit_settings, load_or_fit, stamp  # noqa: E402
from omase.om import optimise_verified  # noqa: E402
from omase.optimality import KKT_TOL  # noqa: E402
from omase.outputs import save_png, write_atomic_text  # noqa: E402
from omase.stability.flutter import flutter  # noqa: E402
from omase.stability.margins import margins  # noqa: E402
from omase.statespace import ASEModel  # noqa: E402
from omase.verification import tolerance_of, unverified, verify  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
CASE = HERE / "afw_like.yaml"


def load(name: str):
    """A sibling script of this folder as a module (``generate``, ``study_flutter_path``, ...), run afresh."""
    spec = importlib.util.spec_from_file_location(f"afw_like_{name}", HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def parser(maxiter: int | None = 30, path_memo: bool = False) -> argparse.ArgumentParser:
    """A study's command line: ``--out``, ``--no-verify``, ``--maxiter`` (SLSQP iterations per round) unless
    None, and ``--path-memo`` for the studies that start from the flutter-only path."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "afw_like", help="report directory")
    ap.add_argument("--no-verify", action="store_true", help="skip the exact check (the report says so)")
    if maxiter is not None:
        ap.add_argument(
            "--maxiter", type=int, default=maxiter, help=f"SLSQP iteration limit per round (default {maxiter})"
        )
    if path_memo:
        ap.add_argument(
            "--path-memo",
            type=Path,
            default=None,
            help="file sharing the flutter-only path within one `omase design` run",
        )
    return ap


def start(ap: argparse.ArgumentParser, argv, histories: bool = False):
    """``(args, case, out)``: the command line read (``--no-verify`` passed on through the environment), the
    AFW-like case, the report folder made (with ``histories/`` for the recorders when asked)."""
    args = ap.parse_args(argv)
    if args.no_verify:
        os.environ["OMASE_VERIFY"] = "0"
    case = load_case(CASE)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    if histories:
        (out / "histories").mkdir(parents=True, exist_ok=True)
    return args, case, out


def verify_on() -> bool:
    """False under `omase design --no-verify` / a study's --no-verify (the environment carries it to the workers;
    read when asked, after the study has read its command line)."""
    return os.environ.get("OMASE_VERIFY", "1") != "0"


class CheckedModel:
    """The case's model whose fit is refitted wherever a point fails the exact check."""

    def __init__(self, case, verify: bool | None = None):
        self.case = case
        self.rfa = load_or_fit(case)
        self.refits: list[str] = []
        self.tol = tolerance_of(case)
        self.verify = verify_on() if verify is None else verify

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
    return f"{none_or(qx, '.3f')} ({kind}) [{none_or(q, '.3f')}]" if kind else pair(qx, q, ".3f")


def verdict_cell(rec: dict) -> str:
    """'yes', or 'NO' with the first reason (the rule of omase analyse)."""
    return "yes" if rec["cleared"] else "NO: " + (rec["reasons"][0] if rec["reasons"] else "")


SLSQP_TOL = 1e-9
SLSQP_MAXITER = 30


def slsqp(maxiter: int = SLSQP_MAXITER) -> om.ScipyOptimizeDriver:
    """SLSQP as every study runs it."""
    return om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=maxiter, tol=SLSQP_TOL, disp=False)


def optimality_cell(opt) -> str:
    """A report's cell for the first-order check of a final design: a converged residual as its bound (its
    round-off digits differ between machines), an unconverged one with its size."""
    if opt is None:
        return "not checked"
    if opt.converged:
        return f"yes (KKT < {KKT_TOL:g})"
    if opt.kkt is None:
        return "NO"
    return f"NO (KKT {opt.kkt:.0e}" + (f", infeasible by {opt.feasibility:.0e}" if opt.feasibility > 1e-4 else "") + ")"


# J's GM_m (Eq. 43) as the KS lower bound of the gain margins, rho per dB: at most ln(2)/rho = 0.07 dB below the
# smaller of two. The paper's min has a kink where two margins are equal (GM_2 = GM_4 at its minimum-J designs):
# an optimum there has no zero gradient for a first-order check to show, and SLSQP creeps along the kink.
GM_KS_RHO = 10.0


# The clearance requirements of docs/conventions.md as optimiser constraints (FM of the lowest instability of any
# kind; the margins of every designed loop).
REQUIREMENTS = {
    "FM": {"lower": 0.44},
    "gm_pos_db": {"lower": 6.0},
    "gm_neg_db": {"upper": -6.0},
    "pm_pos_deg": {"lower": 60.0},
    "pm_neg_deg": {"upper": -60.0},
}


def _descent(prob):
    """``(here, move)``: the design variables' values and ``move(step)``, which sets the design ``step`` (scaled)
    along the descent direction (the objective's negative gradient with the equality constraints' directions
    removed) and evaluates it; None when the problem has no driver's variables or no descent direction."""
    import numpy as np

    dvs = prob.model.get_design_vars(recurse=True, get_sizes=True)
    objs = list(prob.model.get_objectives(recurse=True))
    if not dvs or not objs:  # a problem without a driver's variables (a design kept from an earlier round)
        return None
    obj = objs[0]
    eqs = [n for n, m in prob.model.get_constraints(recurse=True).items() if m.get("equals") is not None]
    tot = prob.compute_totals(of=[obj, *eqs], wrt=list(dvs), return_format="array", driver_scaling=True)
    g, A = tot[0], tot[1:]
    if A.size:
        g = g - A.T @ np.linalg.lstsq(A @ A.T, A @ g, rcond=None)[0]
    if not np.linalg.norm(g):
        return None
    d = -g / np.linalg.norm(g)
    here = {n: np.array(prob.get_val(n), float) for n in dvs}  # G, p_struct, law: promoted names

    def move(step: float) -> None:
        i = 0
        for n, m in dvs.items():
            v = here[n].copy()
            flat = v.reshape(-1)
            idx = m["indices"].as_array() if m.get("indices") is not None else np.arange(flat.size)
            scaler = m["total_scaler"] if m["total_scaler"] is not None else 1.0
            flat[idx] += step * d[i : i + idx.size] / np.broadcast_to(np.asarray(scaler, float), idx.shape)
            i += idx.size
            prob.set_val(n, v)
        prob.run_model()

    return here, move


def jump_along_descent(prob, step: float = 1e-3, unit: str = "psi", prefix: str = "") -> str | None:
    """Why no first-order condition can hold where a driver stopped: the lowest instability a tiny step along the
    descent direction away (``step`` in the driver's scaled design variables), when it is lower than here by more
    than a smooth function could move (a lightly damped mode touching the imaginary axis below the current
    instability makes FM, and J with it, jump). None when nothing jumps. The problem is left at its design.
    ``prefix``: the flight condition's group in a multi-condition problem (``conditions.<name>.``), whose lowest
    instability is watched."""
    descent = _descent(prob)
    if descent is None:
        return None
    here, move = descent
    q0, kind0 = _lowest(prob, prefix)
    move(step)
    q1, kind1 = _lowest(prob, prefix)
    move(0.0)
    if q1 >= q0 * (1 - 1e-2):  # a smooth q_inst moves by O(step) = 1e-3 of itself, not 1 %
        return None
    return (
        f"the minimum lies where another root reaches the imaginary axis: a step of {step:g} (scaled) along the "
        f"descent direction moves the lowest instability from {q0:.4g} {unit} ({kind0}) to {q1:.4g} {unit} ({kind1}), "
        "so J jumps "
        "there and no first-order condition can hold (the KS damping constraint, ks.md, is the smooth way to keep "
        "such a root away)"
    )


def gain_margin_switch(prob, steps: tuple[float, ...] = (1e-4, 1e-3)) -> str | None:
    """Why no first-order condition can hold where a driver stopped: a loop's gain margin GM+ set by two crossings
    at once (two roots reach the imaginary axis at the same gain, at different frequencies), so that a tiny step
    (``steps``, scaled) along the descent direction or against it moves GM+ from one crossing to the other: GM+ is
    the smaller of the two there, a kink of GM_m and of J. None when no loop's crossing frequency moves by more than
    a smooth function could over such a step (1 % and 1 rad/s). The problem is left at its design."""
    descent = _descent(prob)
    if descent is None:
        return None
    here, move = descent
    comp = prob.model.ase.margins

    def crossings() -> dict[str, float]:
        return {f"{lp.actuator} <- {lp.sensor}": lp.gm_pos.omega for lp in comp.result.loops}

    w0 = crossings()
    seen = {}
    for s in (x * sign for x in steps for sign in (1.0, -1.0)):
        move(s)
        for loop, w in crossings().items():
            if w is not None and w0[loop] is not None and abs(w - w0[loop]) > max(1.0, 1e-2 * abs(w0[loop])):
                seen.setdefault(loop, (w0[loop], w))
    move(0.0)
    if not seen:
        return None
    text = "; ".join(f"{loop}: at {a:.3g} and {b:.3g} rad/s" for loop, (a, b) in seen.items())
    return (
        f"the minimum lies where a loop's gain margin is set by two crossings at once ({text}; a step of at most "
        f"{max(steps):g} (scaled) along or against the descent direction moves it from one to the other), a kink of "
        "GM_m and of J, where no first-order condition can hold"
    )


def _lowest(prob, prefix: str = "") -> tuple[float, str]:
    """The problem's lowest instability (q_inst) and its kind, as a report names it."""
    q, q_f = float(prob.get_val(prefix + "q_inst")[0]), float(prob.get_val(prefix + "q_f")[0])
    return q, ("divergence" if q < q_f else f"flutter at {float(prob.get_val(prefix + 'omega_f')[0]):.1f} rad/s")


def verified_run(case, maxiter_or_driver, **kw):
    """One verified design run (optimise - check - refit, :func:`omase.om.optimise_verified`) of the case:
    SLSQP with ``maxiter`` iterations per round (an int) or the driver a callable makes."""
    os.environ.setdefault("OPENMDAO_REPORTS", "0")
    make = maxiter_or_driver if callable(maxiter_or_driver) else (lambda: slsqp(maxiter_or_driver))
    return optimise_verified(case, make, verify=verify_on(), **kw)


def values(p, keys) -> dict[str, np.ndarray]:
    """The problem's values of ``keys``, flat copies (the problem is cleaned up after)."""
    return {k: np.array(p.get_val(k)).ravel().copy() for k in keys}


def counts(res) -> dict[str, int]:
    """SLSQP iterations, evaluations and gradients over every round of a verified run."""
    return dict(
        iterations=sum(int(d._scipy_optimize_result.nit) for d in res.drivers),
        n_eval=sum(d.result.model_evals for d in res.drivers),
        n_grad=sum(d.result.deriv_evals for d in res.drivers),
    )


def recorded(recorder: Path, n_rounds: int, keys) -> list[list[dict]]:
    """The driver evaluations of every round of a verified run, as recorded (round r > 0 beside the first
    recorder, ``<stem>.round<r><suffix>``), each as :func:`values`."""
    rp = Path(recorder)
    out = []
    for r in range(n_rounds):
        f = rp if r == 0 else rp.with_name(f"{rp.stem}.round{r}{rp.suffix}")
        cr = om.CaseReader(str(f))
        out.append([values(c, keys) for c in (cr.get_case(i) for i in cr.list_cases("driver", out_stream=None))])
    return out


def none_or(v, spec: str) -> str:
    """A number of a table, or "none" (no crossing, no instability below q_max)."""
    return "none" if v is None else format(v, spec)


def pair(a, b, spec: str = ".3f") -> str:
    """``state space [exact]`` for a table cell."""
    return f"{none_or(a, spec)} [{none_or(b, spec)}]"


def margin_cell(rec: dict, actuator: str, name: str, spec: str = ".2f") -> str:
    """One margin of the loop of ``actuator`` in a design record, state space [exact]; "-" without the loop."""
    for lp in rec["margins"]:
        if lp["actuator"] == actuator:
            return pair(lp[name], lp[f"{name}_exact"], spec)
    return "-"


def rounds_lines(runs, more=None) -> list[str]:
    """The verification rounds of each ``(label, run)`` as a report's nested list; ``more(run)``: the further
    lines a study adds under a run."""
    lines = []
    for label, r in runs:
        lines.append(f"- {label}:")
        lines += [f"  - {x}" for x in r["rounds"]]
        lines += more(r) if more is not None else []
    return lines


def subplots(*args, **kw):
    """``plt.subplots`` on the Agg backend (no screen needed)."""
    return plt.subplots(*args, **kw)


def save_figure(fig, path: Path, title: str) -> None:
    """Title, layout and an atomic write (never half a picture)."""
    fig.suptitle(title, wrap=True)
    fig.tight_layout()
    save_png(fig, path)
    plt.close(fig)


def finish(out: Path, study: str, records: list[dict], lines: list[str], shown: slice) -> int:
    """The study's designs (``designs/<study>.json``) and report (``<study>.md``) written, part of it shown."""
    write_designs(out, study, records)
    write_atomic_text(out / f"{study}.md", "\n".join(lines))
    print("\n".join(lines[shown]))
    return 0
