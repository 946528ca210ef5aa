"""Flutter requirement as q_f (Eq. 10) or as a KS damping constraint, through the change of mechanism.

    python cases/afw_like/study_ks.py [--maxiter N]     # writes reports/afw_like/ks.md and ks.png

G1 = G3 = 0, G4 designed, G2 held to the roll requirement (equality constraint); SLSQP maximises the
smallest gain margin (J with the 1/FM term off: J = 1/GM_m) from the start law (G4 = 0, which flutters
below q_d) subject to the flutter requirement posed two ways:

- ``FM >= 0.44`` with q_f from root finding (Eq. 10, 18): exact, but q_f has a kink where the critical
  branch changes (the change of mechanism of the flutter-only path, study_flutter_path.py);
- ``ks_damping <= 0``: KS of Re(lambda)/|lambda| of every oscillatory root at 24 dynamic pressures up to
  q_d (1 + 0.44): no root finding, smooth through the change.

Both optimisation paths, and the two constraint functions scanned along G4, are written to the report.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import openmdao.api as om  # noqa: E402

from omase.analysis import model_of  # noqa: E402
from omase.case import load_case, write_atomic_text  # noqa: E402
from omase.om import optimise_verified  # noqa: E402
from omase.om.verified import design_record  # noqa: E402
from omase.stability.damping import damping_ks  # noqa: E402
from omase.stability.flutter import flutter  # noqa: E402
from omase.stability.frequency_domain import FDSystem, exact_flutter  # noqa: E402
from omase.static_aeroelastic import control_effectiveness  # noqa: E402

HERE = Path(__file__).resolve().parent
SLSQP_TOL = 1e-4  # J and the margins to about four digits; tighter only creeps along a flat, non-smooth optimum
ROOT = HERE.parents[1]
FM_REQ = 0.44
KEYS = ("G_closed", "q_f", "FM", "gm_pos_db", "J", "ks_damping")


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"afw_like_{name}", HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run(case, constraint: str, maxiter: int, recorder: Path) -> dict:
    """SLSQP with the flutter requirement as ``FM`` (q_f) or ``ks`` (KS damping), verified and refitted as needed."""
    os.environ.setdefault("OPENMDAO_REPORTS", "0")
    gen = _load("generate")
    cons = {"FM": {"lower": FM_REQ}} if constraint == "FM" else {"ks_damping": {"upper": 0.0}}
    t0 = time.perf_counter()
    res = optimise_verified(
        case,
        lambda: om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=maxiter, tol=SLSQP_TOL, disp=False),
        verify=_load("exact_check").VERIFY,
        recorder=recorder,
        constraints=cons,
        gains=[("TE_in", "roll_rate"), ("TE_out", "roll_rate")],
        dependent="TE_in",
        roll=gen.roll_spec(case),
        loops=[(1, 0), (3, 0)],
        roll_constraint=True,
        fm_weight=0.0,
        ks_damping={"fm_req": FM_REQ},
    )
    p = res.problem
    seconds = time.perf_counter() - t0
    out = {k: np.array(p.get_val(k)).ravel().copy() for k in KEYS}
    out |= dict(
        seconds=seconds,
        success=bool(res.driver.result.success),
        message=res.message,
        iterations=sum(int(d._scipy_optimize_result.nit) for d in res.drivers),
        n_eval=sum(d.result.model_evals for d in res.drivers),
        n_grad=sum(d.result.deriv_evals for d in res.drivers),
        verified=res.verified,
        rounds=res.history_lines(),
        record=design_record(
            p, "ks", "FM >= 0.44 (q_f)" if constraint == "FM" else "KS damping <= 0", res.verification
        ),
    )
    p.cleanup()
    out["path"] = []
    for r in range(len(res.rounds)):
        f = recorder if r == 0 else recorder.with_name(f"{recorder.stem}.round{r}{recorder.suffix}")
        cr = om.CaseReader(str(f))
        out["path"] += [
            {k: np.array(c.get_val(k)).ravel().copy() for k in KEYS}
            for c in (cr.get_case(i) for i in cr.list_cases("driver", out_stream=None))
        ]
    return out


def scan(case, g4: np.ndarray) -> dict:
    """q_f and the KS damping along G4 with G2 from the roll requirement (baseline structure)."""
    gen = _load("generate")
    m = model_of(case)
    spec = gen.roll_spec(case)
    L = control_effectiveness(m.Ks, m.rfa.A0, case.q_design, np.array(spec["r"]), spec["rigid"]).elastic
    L = L[list(m.surface_of)]
    L_req = float(case.G[:, 0] @ L)
    qf, qx, ks = [], [], []
    sysx = FDSystem.from_case(case)
    for g in g4:
        G = np.zeros_like(case.G)
        G[3, 0] = g
        G[1, 0] = (L_req - g * L[3]) / L[1]  # Eq. 40
        qf.append(flutter(m, case.q_max, G=G).q_f or case.q_max)
        qx.append(exact_flutter(sysx.with_gains(G), case.q_max).q_f or case.q_max)
        ks.append(damping_ks(m.pencil(), case.q_design, G, fm_req=FM_REQ, derivatives=False).value)
    return {"g4": g4, "q_f": np.array(qf), "q_f_exact": np.array(qx), "ks": np.array(ks)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--maxiter", type=int, default=30)
    ap.add_argument("--scan", type=int, default=41, help="points of the G4 scan")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "afw_like", help="report directory")
    ap.add_argument("--no-verify", action="store_true", help="skip the exact check (the report says so)")
    args = ap.parse_args(argv)
    if args.no_verify:
        os.environ["OMASE_VERIFY"] = "0"
    case = load_case(HERE / "afw_like.yaml")
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "histories").mkdir(parents=True, exist_ok=True)
    runs = {c: run(case, c, args.maxiter, out / "histories" / f"ks_{c}.sql") for c in ("FM", "ks")}
    sc = scan(case, np.linspace(0.0, -0.045, args.scan))
    q_top = case.q_design * (1 + FM_REQ)

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    a = ax[0]
    a.plot(sc["g4"], sc["q_f"], "k-", label="q_f (state space, root finding)")
    a.plot(sc["g4"], sc["q_f_exact"], "k:", lw=2, label="q_f (exact, tabulated Q)")
    a.axhline(q_top, color="0.5", ls="--", label="q_d (1 + 0.44)")
    a.set_xlabel("G4 [rad/(rad/s)]")
    a.set_ylabel("q_f [psi]")
    b = a.twinx()
    b.plot(sc["g4"], sc["ks"], "C1-", label="KS damping")
    b.axhline(0.0, color="C1", ls=":")
    b.set_ylabel("KS of Re(lambda)/|lambda|", color="C1")
    a.set_title("constraints along G4 (G2 from the roll requirement)", wrap=True)
    a.legend(loc="lower left", fontsize=8)
    for (c, r), col in zip(runs.items(), ("C0", "C3")):
        g4 = [e["G_closed"][3] for e in r["path"]]
        lab = "q_f-based (FM >= 0.44)" if c == "FM" else "KS damping <= 0"
        ax[1].plot(g4, "o-", color=col, ms=3, label=lab)
        ax[2].plot([e["gm_pos_db"].min() for e in r["path"]], "o-", color=col, ms=3, label=lab)
    ax[1].set_xlabel("SLSQP evaluation")
    ax[1].set_ylabel("G4")
    ax[1].legend(fontsize=8)
    ax[2].set_xlabel("SLSQP evaluation")
    ax[2].set_ylabel("GM_m [dB]")
    for x in ax:
        x.grid(alpha=0.3)
    fig.suptitle("AFW-like wing: maximise GM_m subject to the flutter requirement, q_f-based vs KS damping", wrap=True)
    fig.tight_layout()
    fig.savefig(out / "ks.png", dpi=130)
    plt.close(fig)

    i_kink = int(np.argmax(sc["q_f"]))
    lines = [
        "# AFW-like wing: q_f-based flutter constraint versus a KS damping constraint",
        "",
        "Written by `python cases/afw_like/study_ks.py`. G1 = G3 = 0; SLSQP maximises GM_m (J = 1/GM_m) over G4",
        "with G2 held to the roll requirement, from the start law (G4 = 0, which flutters below q_d), subject",
        f"to the flutter requirement as FM >= {FM_REQ} (q_f by root finding) or as KS damping <= 0 (KS, rho = 1000,",
        f"of Re(lambda)/|lambda| of every oscillatory root at 24 points up to q_d (1 + {FM_REQ}) = {q_top:.2f} psi),",
        "each run an optimise - verify - refit loop. The KS damping is a state-space quantity (damping off the",
        "imaginary axis is not tabulated, so it has no exact counterpart); q_f and the margins of the final",
        "designs are verified [exact values in brackets]:",
        "",
        "| constraint | G2 | G4 | q_f [psi] | FM | KS damping | GM_2 [dB] | GM_4 [dB] | verified | "
        "SLSQP it. / f / grad | "
        "exit |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def mex(rec, loop):
        for lp in rec["margins"]:
            if lp["actuator"] == loop:

                def f(v):
                    return "none" if v is None else f"{v:.2f}"

                return f"{f(lp['gm_pos_db'])} [{f(lp['gm_pos_db_exact'])}]"
        return "-"

    for c, r in runs.items():
        g, rec = r["G_closed"], r["record"]
        qf = "none" if rec["q_f"] is None else f"{rec['q_f']:.3f}"
        qx = "none" if rec["q_f_exact"] is None else f"{rec['q_f_exact']:.3f}"
        lines.append(
            f"| {'FM >= 0.44 (q_f)' if c == 'FM' else 'KS damping <= 0'} | {g[1]:.4f} | {g[3]:.4f} | "
            f"{qf} [{qx}] | {r['FM'][0]:.3f} | {r['ks_damping'][0]:.4f} | {mex(rec, 'TE_in')} | "
            f"{mex(rec, 'TE_out')} | {'yes' if r['verified'] else 'NO'} | {r['iterations']} / {r['n_eval']} / "
            f"{r['n_grad']} | {r['message']} |"
        )
    lines += ["", "Verification rounds:", ""]
    for c, r in runs.items():
        lines.append(f"- {'FM >= 0.44 (q_f)' if c == 'FM' else 'KS damping <= 0'}:")
        lines += [f"  - {x}" for x in r["rounds"]]
    lines += [
        "",
        f"Along G4 (left), q_f peaks at {sc['q_f'][i_kink]:.3f} psi (exact {sc['q_f_exact'][i_kink]:.3f}) near G4 = "
        f"{sc['g4'][i_kink]:.4f}: the change of",
        "flutter mechanism, where q_f has a kink and dq_f/dG4 changes sign abruptly. The KS damping has no kink",
        "there; it is conservative by design (it bounds the largest Re(lambda)/|lambda| from above, and the",
        "1 % structural damping keeps it near -0.01 at low q, so KS <= 0 asks for a little more than FM >= 0.44).",
        "Both runs cross the change of mechanism on their way from the start law; the path plots (middle, right)",
        "show how each constraint leads SLSQP through it. KS costs one eigen-solution per grid point and no",
        "root finding.",
        "",
        "![q_f and KS along G4, and the two optimisation paths](ks.png)",
        "",
    ]
    _load("exact_check").write_designs(out, "ks", [r["record"] for r in runs.values()])
    write_atomic_text(out / "ks.md", "\n".join(lines))
    print("\n".join(lines[7:11]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
