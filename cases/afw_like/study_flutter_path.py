"""Design for flutter margin only on the AFW-like wing (the paper's Figs. 3-7).

    python cases/afw_like/study_flutter_path.py     # writes reports/afw_like/flutter_path.md and PNGs

G1 = G3 = 0; G4 stepped so that each step is expected, from the previous point's constrained derivative
(Eq. 41), to raise q_f by 0.1 psi; G2 dependent (the roll requirement, Eq. 40). At each point: q_f and
omega_f calculated beside those expected from the previous point (Figs. 3-4), the constrained derivatives
(Fig. 5), and the gain and phase margins of loops 2 and 4 at q_d (Figs. 6-7). A change of flutter mechanism
(the critical root switching to another branch, or q_f falling when it was expected to rise) is detected and
named; the procedure then returns to the best point and stops, as the paper's did.
"""

from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np

from omase.analysis import sensitivities
from omase.fits import load_or_fit
from omase.outputs import write_atomic

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.append(str(Path(__file__).resolve().parent))  # study_frame.py, beside this script
import study_frame as frame  # noqa: E402


def evaluate(cm, case, G: np.ndarray, L: np.ndarray, label: str = "") -> dict:
    """q_f, omega_f (state space and exact), the flutter root's starting frequency, constrained derivatives and
    the margins of loops 2 and 4, on a fit checked against the exact solution at this point (refitted if not)."""
    m, fr, mr, v = cm.analyse(G, loops=[(1, 0), (3, 0)], label=label)
    s = sensitivities(m, case.q_max, None)["d"]
    dq = np.array([s["q_f"][f"G[{i},0]"] for i in range(4)])
    dw = np.array([s["omega_f"][f"G[{i},0]"] for i in range(4)])
    dq_c, dw_c = dq - (L / L[1]) * dq[1], dw - (L / L[1]) * dw[1]  # Eq. 41
    by = {lp.i: lp for lp in mr.loops}
    mg = {}
    for i in (1, 3):
        lp = by.get(i)
        for key in ("gm_pos", "gm_neg", "pm_pos", "pm_neg"):
            mg[f"{key}_{i + 1}"] = None if (lp is None or not mr.stable) else getattr(lp, key).value
    branch_start = abs(fr.sweep.lam[0, fr.critical.branch].imag) if fr.critical is not None else None
    return {
        "G": G.copy(),
        "q_f": fr.q_f,
        "omega_f": fr.omega_f,
        "q_f_exact": v.q_f_exact,
        "omega_f_exact": v.omega_f_exact,
        "verified": v.ok,
        "branch_start": branch_start,
        "dq_c": dq_c,
        "dw_c": dw_c,
        "stable_at_qd": mr.stable,
        "analysis": (m, fr, mr, v),
        **mg,
    }


def flutter_path(case, dq_step: float = 0.1, max_steps: int = 20, bound: float = 0.16) -> dict:
    gen = frame.load("generate")
    cm = frame.CheckedModel(case)
    L = np.array([row[3] for row in gen.table1(case, load_or_fit(case))])
    L_req = float(case.G[:, 0] @ L)

    def gains(g4: float) -> np.ndarray:
        G = np.zeros((4, 1))
        G[3, 0] = g4
        G[1, 0] = (L_req - g4 * L[3]) / L[1]  # dependent G2
        return G

    path = [evaluate(cm, case, gains(0.0), L, "step 0")]
    expected = [(path[0]["q_f"], path[0]["omega_f"])]
    change = None
    misses = []  # steps whose result the previous point's derivatives did not predict
    for _ in range(max_steps):
        p = path[-1]
        d4 = dq_step / p["dq_c"][3]
        g4 = p["G"][3, 0] + d4
        G = gains(g4)
        if np.any(np.abs(G) > bound):
            break
        nxt = evaluate(cm, case, G, L, f"step {len(path)}")
        exp_q, exp_w = p["q_f"] + p["dq_c"][3] * d4, p["omega_f"] + p["dw_c"][3] * d4
        path.append(nxt)
        expected.append((exp_q, exp_w))
        switched = (
            nxt["branch_start"] is not None
            and p["branch_start"] is not None
            and abs(nxt["branch_start"] - p["branch_start"]) > 0.05 * p["branch_start"]
        )
        missed = nxt["q_f"] is not None and (
            abs(nxt["q_f"] - exp_q) > 0.5 * dq_step or abs(nxt["omega_f"] - exp_w) > 0.02 * exp_w
        )
        if (switched or missed) and change is None:
            change = {"from": p, "to": nxt, "switched": switched, "exp_q": exp_q, "exp_w": exp_w, "step": len(path) - 2}
        if missed:
            misses.append(len(path) - 1)
        if nxt["q_f"] is None or nxt["q_f"] < p["q_f"]:
            break  # q_f fell: return to the best point, as the paper did
    best = max(range(len(path)), key=lambda i: path[i]["q_f"] or -np.inf)
    return {
        "path": path,
        "expected": expected,
        "change": change,
        "best": best,
        "L": L,
        "L_req": L_req,
        "misses": misses,
        "refits": cm.refits,
    }


def shared_path(case, memo: Path | None) -> dict:
    """:func:`flutter_path` computed once per ``omase design`` run: the first study that needs it writes it to
    ``memo`` (a file in the run's private scratch folder, written whole or not at all), the others read it.
    The path is deterministic, so a study that finds no memo yet computes the same path itself."""
    if memo is not None and memo.is_file():
        with open(memo, "rb") as f:
            return pickle.load(f)
    res = flutter_path(case)
    if memo is not None:
        write_atomic(memo, lambda fh: pickle.dump(res, fh, protocol=pickle.HIGHEST_PROTOCOL))
    return res


def main(argv=None) -> int:
    args, case, out = frame.start(frame.parser(maxiter=None, path_memo=True), argv)
    res = shared_path(case, args.path_memo)
    path, exp, change, best = res["path"], res["expected"], res["change"], res["best"]
    bp = path[best]
    g4 = np.array([p["G"][3, 0] for p in path])
    fig, ax = frame.subplots(3, 2, figsize=(11, 11))
    ax[0, 0].plot(g4, [p["q_f"] for p in path], "o-", label="calculated")
    ax[0, 0].plot(g4[1:], [e[0] for e in exp[1:]], "s--", label="expected from previous point")
    ax[0, 0].axhline(case.q_design, color="k", lw=0.8, ls=":", label="q_d")
    ax[0, 0].set_ylabel("q_f [psi]")
    ax[0, 1].plot(g4, [p["omega_f"] for p in path], "o-", label="calculated")
    ax[0, 1].plot(g4[1:], [e[1] for e in exp[1:]], "s--", label="expected")
    ax[0, 1].set_ylabel("omega_f [rad/s]")
    for i in (0, 2, 3):
        ax[1, 0].plot(
            g4, [p["dq_c"][i] for p in path], "o-", label=rf"$\partial q_f/\partial \tilde G_{i + 1}$ (Eq. 41)"
        )
    ax[1, 0].set_ylabel("constrained derivative [psi s]")

    def margin_curves(a, keys):
        """One curve per margin that exists somewhere on the path; the others are named as absent."""
        absent = []
        for key, st, label in keys:
            vals = [np.nan if p[key] is None else p[key] for p in path]
            if np.all(np.isnan(vals)):
                absent.append(label)
            else:
                a.plot(g4, vals, st, label=label)
        if absent:
            a.plot([], [], " ", label=f"no crossing in range: {', '.join(absent)}")

    margin_curves(
        ax[1, 1],
        [
            (f"gm_{s}_{i}", st, f"GM{'+' if s == 'pos' else '-'} loop {i}")
            for s, i, st in (("pos", 2, "o-"), ("pos", 4, "s-"), ("neg", 2, "o--"), ("neg", 4, "s--"))
        ],
    )
    ax[1, 1].set_ylabel("gain margin at q_d [dB]")
    for j, sign in enumerate(("pos", "neg")):
        pm = f"PM{'+' if sign == 'pos' else '-'}"
        margin_curves(ax[2, j], [(f"pm_{sign}_{i}", st, f"{pm} loop {i}") for i, st in ((2, "o-"), (4, "s-"))])
        ax[2, j].set_ylabel(f"phase margin {pm} at q_d [deg]")
    for a in ax.ravel():
        a.set_xlabel("G4 [rad s/rad]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    frame.save_figure(
        fig, out / "flutter-path.png", "AFW-like wing: design for flutter margin only (G1 = G3 = 0, G2 dependent)"
    )

    lines = [
        "# AFW-like wing: design for flutter margin only (the paper's Figs. 3-7)",
        "",
        "Written by `python cases/afw_like/study_flutter_path.py`. Not the AFW data. Each step changes G4 by",
        "0.1 psi / (dq_f/dG~4) of the previous point (Eq. 41), G2 = (L_req - G4 L4)/L2, G1 = G3 = 0.",
        "",
        "State-space values beside the exact frequency-domain solution of the tabulated Q(ik) [in brackets]; each",
        "point is checked, and the fit refitted where the check fails (listed below the table).",
        "",
        "| step | G2 | G4 | q_f [psi] [exact] | expected q_f | omega_f [rad/s] [exact] | expected omega_f | dq/dG~4 | "
        "GM+_2 [dB] | GM+_4 [dB] | verified |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def f(v, spec):
        return "-" if v is None else format(v, spec)

    for i, (p, e) in enumerate(zip(path, exp)):
        lines.append(
            f"| {i} | {p['G'][1, 0]:.4f} | {p['G'][3, 0]:.4f} | {p['q_f']:.4f} [{f(p['q_f_exact'], '.4f')}] | "
            f"{e[0]:.4f} | {p['omega_f']:.2f} [{f(p['omega_f_exact'], '.2f')}] | {e[1]:.2f} | {p['dq_c'][3]:.3f} | "
            f"{f(p['gm_pos_2'], '.2f')} | {f(p['gm_pos_4'], '.2f')} | {'yes' if p['verified'] else 'NO'} |"
        )
    lines.append("")
    if res["refits"]:
        lines += ["Refits along the path:", ""] + [f"- {r}" for r in res["refits"]] + [""]
    else:
        lines += ["The case's fit holds at every point of the path (no refit).", ""]
    if change is not None:
        a, b = change["from"], change["to"]
        what = (
            f"the critical root switched from the branch that starts at {a['branch_start']:.1f} rad/s to the one "
            f"at {b['branch_start']:.1f} rad/s"
            if change["switched"]
            else f"the first-order prediction failed: q_f {b['q_f']:.4f} psi where {change['exp_q']:.4f} was expected, "
            f"omega_f {b['omega_f']:.1f} rad/s where {change['exp_w']:.1f} was expected"
        )
        lines += [
            f"**Change of flutter mechanism** between G4 = {a['G'][3, 0]:.4f} and {b['G'][3, 0]:.4f} (steps "
            f"{change['step']} to {change['step'] + 1}): {what}; the constrained derivative dq_f/dG~4 went from "
            f"{a['dq_c'][3]:.1f} to {b['dq_c'][3]:.1f}.",
            "As in the paper, the procedure went on until q_f fell, then returned to the best point "
            f"(step {best}: "
            f"G4 = {path[best]['G'][3, 0]:.4f}, G2 = {path[best]['G'][1, 0]:.4f}, q_f = "
            f"{path[best]['q_f']:.4f} psi) and stopped.",
            "",
        ]
    else:
        lines += [f"No change of mechanism before the gain bound; best point: step {best}.", ""]
    rec = frame.record("flutter_path", "best point", *bp["analysis"])
    lines += [
        "Expected values agree with the calculated ones to first order away from the change; near it the",
        "derivatives change fast (the paper saw the same between G4 = 0.065 and 0.075).",
        "",
        "The path follows q_f, the oscillatory flutter point, as the paper's procedure does. Eq. 10 counts every",
        f"root: at the best point the lowest instability is {frame.instability_text(rec)}, so the point is "
        + (
            "cleared by the rule of `omase analyse`."
            if rec["cleared"]
            else "not cleared by the rule of `omase analyse`: " + "; ".join(rec["reasons"]) + "."
        ),
        "",
        "![flutter path](flutter-path.png)",
        "",
    ]
    best_record = frame.record("flutter_path", f"best point (step {best})", *bp["analysis"])
    return frame.finish(out, "flutter_path", [best_record], lines, slice(5, None))


if __name__ == "__main__":
    raise SystemExit(main())
