"""The cost of one structural design evaluation of the AFW-like wing, for `omase bench` (JSON on stdout).

    python cases/afw_like/structure_cost.py [--repeat 3]

At a design far from the baseline (gauges 1.91, 1.11, 1.04, 0.5, balance mass 0.4; the flutter path's start gains):

- the design path: one evaluation of the multi-design-basis case's OpenMDAO problem (flutter, margins) and its
  analytic totals of q_inst, q_f, omega_f and the margins with respect to the structural variables and the gains;
- central differences of the design path: two evaluations per structural variable (their count times one);
- the fresh chain at that design: a modal analysis of the FE model (20 modes), the doublet-lattice tables of the new
  modes (no cache), one minimum-state fit with the path's lag count (no search, no check) and the flutter and margin
  solutions of the new model: what one evaluation costs without a fixed basis (an automatic, verified fit tries
  several candidates and costs several times that fit).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from omase.aero.dlm import forget_pressure_influence
from omase.bench import median_time
from omase.case import load_case
from omase.rfa import default_lags, fit_minimum_state, normalised_weights
from omase.stability.flutter import flutter
from omase.stability.margins import margins
from omase.statespace import ASEModel
from omase.structure.beam import assemble, modal_analysis

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.append(str(HERE))  # generate.py and check_structure_derivatives.py, beside this script
import check_structure_derivatives as csd  # noqa: E402
import generate as gen  # noqa: E402

OUTS = ["q_inst", "q_f", "omega_f", "gm_pos_db", "pm_pos_deg", "pm_neg_deg"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="repeats of the design-path timings (default 3)")
    args = ap.parse_args(argv)
    case = load_case(HERE / "afw_like_structure.yaml")
    p = csd.DESIGNS["far design"]
    G = csd.start_gains()
    prob = csd.path_problem(case, G)
    step = [0.0]

    def evaluate():  # a slightly different design each time: nothing is reused from the previous evaluation
        step[0] += 1e-9
        prob.set_val("p_struct", p + step[0])
        prob.run_model()

    def with_gradients():
        evaluate()
        prob.compute_totals(of=OUTS, wrt=["p_struct", "G"])

    evaluate()
    t_eval = median_time(evaluate, args.repeat)
    t_grad = median_time(with_gradients, args.repeat)
    n_states = int(prob.model.ase.options["model"].pencil().N)
    prob.cleanup()

    bm = gen.fe_beam(p)
    t0 = time.perf_counter()
    K, M, _ = assemble(bm)
    modal_analysis(bm, case.n, K, M)
    t_modes = time.perf_counter() - t0
    forget_pressure_influence()  # a first solve: PanelAero's influence matrices too, as on a wing never solved
    t0 = time.perf_counter()  # the new case: its modes again (milliseconds) and its DLM tables, not cached
    fresh = gen.afw_like(cache_dir=None, bm=bm, n_modes=case.n)
    t_dlm = time.perf_counter() - t0
    fresh.G, fresh.q_design, fresh.q_max = G, case.q_design, case.q_max
    n_lags = int(np.load(HERE / "afw_like_structure.rfa.npz")["lags"].size)
    t0 = time.perf_counter()
    Qf = np.concatenate([fresh.Qs, fresh.Qc], axis=2)
    lags = default_lags(n_lags, min(1.0, float(case.k[-1])))
    fit = fit_minimum_state(case.k, Qf, case.n, lags, normalised_weights(Qf))
    t_fit = time.perf_counter() - t0
    t0 = time.perf_counter()
    m = ASEModel.from_case(fresh, fit)
    flutter(m, case.q_max)
    margins(m, case.q_design, loops=csd.LOOPS)
    t_stab = time.perf_counter() - t0
    out = {
        "states": n_states,
        "structural_variables": int(p.size),
        "path_evaluation_s": t_eval,
        "path_evaluation_with_gradients_s": t_grad,
        "central_differences_s": 2 * p.size * t_eval,
        "fresh_s": t_modes + t_dlm + t_fit + t_stab,
        "fresh_split_s": {"modes": t_modes, "dlm": t_dlm, "fit": t_fit, "flutter_margins": t_stab},
        "fresh_fit_lags": n_lags,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
