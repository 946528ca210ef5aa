"""The paper's design start point on the AFW-like wing: its Table 2 (flutter derivatives) and Fig. 2.

    python cases/afw_like/study_start.py        # writes reports/afw_like/start.md and start-rootlocus.png

Start law: surface 2 alone, G2 = -0.124, meeting the (scaled) roll requirement of Eq. 40. Table 2:
dq_f/dG_i (Eq. 18 with Eq. 28) and the constrained dq_f/dG~_i = dq_f/dG_i - (L_i/L_2) dq_f/dG_2 (Eq. 41), each
analytic beside central differences of the full flutter solution (the constrained ones with G2 re-solved
from the requirement).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from omase.analysis import sensitivities
from omase.fits import load_or_fit
from omase.plots import root_locus
from omase.stability.flutter import flutter

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.append(str(Path(__file__).resolve().parent))  # study_frame.py, beside this script
import study_frame as frame  # noqa: E402

PAPER = {"dq": [-0.31, 4.14, 1.23, 7.60], "dq_c": [-1.27, None, 0.22, 6.08]}  # the paper's Table 2 (AFW)


def table2(case, h: float = 1e-5) -> dict:
    """Analytic and finite-difference dq_f/dG_i and constrained dq_f/dG~_i at the case's gains, on the case's
    fit checked against the exact solution there (refitted if it fails); the open loop beside it."""
    gen = frame.load("generate")
    cm = frame.CheckedModel(case)
    L = np.array([row[3] for row in gen.table1(case, load_or_fit(case))])
    L_req = float(case.G[:, 0] @ L)
    G0 = np.zeros_like(case.G)
    open_loop = cm.analyse(G0, label="open loop")
    model, res, mr, v = cm.analyse(case.G, label="start law")
    d = sensitivities(model, case.q_max, None)["d"]["q_f"]
    dq = np.array([d[f"G[{i},0]"] for i in range(4)])
    dq_c = dq - (L / L[1]) * dq[1]  # Eq. 41

    def q_f(G):
        return flutter(model.with_(G=G), case.q_max).q_f

    fd, fd_c = np.zeros(4), np.zeros(4)
    for i in range(4):
        for sgn in (1.0, -1.0):
            G = case.G.copy()
            G[i, 0] += sgn * h
            fd[i] += sgn * q_f(G) / (2 * h)
            if i != 1:  # the dependent gain re-solved from the roll requirement (Eq. 40)
                G[1, 0] = (L_req - sum(G[j, 0] * L[j] for j in range(4) if j != 1)) / L[1]
                fd_c[i] += sgn * q_f(G) / (2 * h)
    return {
        "q_f": res.q_f,
        "omega_f": res.omega_f,
        "verification": v,
        "open_loop": open_loop,
        "refits": cm.refits,
        "records": [
            frame.record("start", "open loop", *open_loop, q_design=case.q_design),
            frame.record("start", "start law (G2 = -0.124)", model, res, mr, v),
        ],
        "L": L,
        "L_req": L_req,
        "dq": dq,
        "fd": fd,
        "dq_c": dq_c,
        "fd_c": fd_c,
        "result": res,
    }


def main(argv=None) -> int:
    _, case, out = frame.start(frame.parser(maxiter=None), argv)
    t = table2(case)
    v, (_, ol, _, vo) = t["verification"], t["open_loop"]
    root_locus(
        t["result"],
        out / "start-rootlocus.png",
        title="AFW-like wing, start law (G2 = -0.124): root loci over q",
        q_unit="psi",
        max_omega=400,
    )
    lines = [
        "# AFW-like wing: design start point (the paper's Table 2 and Fig. 2)",
        "",
        "Written by `python cases/afw_like/study_start.py`. Not the AFW data (see `cases/afw_like/README.md`).",
        f"Start law: surface 2 alone, G2 = {case.G[1, 0]}, roll requirement L_req = {t['L_req']:.2f} lb in s/rad",
        f"(Eq. 40, scaled like the paper's -3000); q_d = {case.q_design} psi. Flutter at the case's V, state space",
        "beside the exact frequency-domain solution of the tabulated doublet-lattice Q(ik) [in brackets]:",
        "",
        "| law | q_f [psi] | omega_f [rad/s] | verified | the paper's AFW |",
        "|---|---|---|---|---|",
        f"| open loop | {ol.q_f:.4f} [{_f(vo.q_f_exact, '.4f')}] | {ol.omega_f:.2f} [{_f(vo.omega_f_exact, '.2f')}] | "
        f"{'yes' if vo.ok else 'NO'} | 1.943 psi |",
        f"| start law | {t['q_f']:.4f} [{_f(v.q_f_exact, '.4f')}] | "
        f"{t['omega_f']:.2f} [{_f(v.omega_f_exact, '.2f')}] | "
        f"{'yes' if v.ok else 'NO'} | 1.382 psi |",
        "",
        f"The fit: {_fit_line(case)}." + (" Refitted at: " + "; ".join(t["refits"]) + "." if t["refits"] else ""),
        "",
        "Table 2 (flutter derivatives of the start law):",
        "",
        "| surface | G_i [rad s/rad] | dq_f/dG_i analytic | FD | paper "
        "| dq_f/dG~_i analytic (Eq. 41) | FD (G2 re-solved) | paper |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, name in enumerate(case.surfaces):
        c_an = "-" if i == 1 else f"{t['dq_c'][i]:.4f}"
        c_fd = "-" if i == 1 else f"{t['fd_c'][i]:.4f}"
        pc = PAPER["dq_c"][i]
        lines.append(
            f"| {i + 1} {name} | {case.G[i, 0]:g} | {t['dq'][i]:.4f} | {t['fd'][i]:.4f} | {PAPER['dq'][i]} | "
            f"{c_an} | {c_fd} | {'-' if pc is None else pc} |"
        )
    rel = np.max(np.abs(t["dq"] - t["fd"]) / np.maximum(np.abs(t["fd"]), 1e-12))
    big = int(np.argmax(np.where(np.arange(4) == 1, -np.inf, np.abs(t["dq_c"]))))
    lines += [
        "",
        f"Analytic and finite-difference derivatives agree to {rel:.1e} (relative, worst of the four). Units: psi per",
        f"rad/(rad/s). The largest constrained derivative here is surface {big + 1} ({case.surfaces[big]}); in the",
        "paper it is surface 4 (TE outboard). This wing's values differ from the AFW's (its leading-edge surfaces are",
        "far more effective through twist, Table 1), so its design path will too.",
        "",
        "![start-point root loci](start-rootlocus.png)",
        "",
    ]
    return frame.finish(out, "start", t["records"], lines, slice(4, None))


def _f(v, spec: str) -> str:
    return "not checked" if v is None else format(v, spec)


def _fit_line(case) -> str:
    rfa = load_or_fit(case)
    prov = json.loads(rfa.provenance) if rfa.provenance else {}
    if not prov:
        return f"{rfa.lags.size}-lag minimum-state fit as the case fixes it"
    return (
        f"the case's automatic minimum-state fit ({rfa.lags.size} lags, k <= {prov['chosen']['k_max']:.3g}, "
        "verified at " + "; ".join(c["label"] for c in prov["conditions"]) + ")"
    )


if __name__ == "__main__":
    raise SystemExit(main())
