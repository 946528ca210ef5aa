"""check_totals through the whole ASEDesignGroup at three design points of the ASE section.

The case is ``ase2`` (the flap split into two halves on separate actuators): the inner gain is
dependent (lift-per-pitch-rate requirement, Eq. 40-41), the outer gain, the actuator parameters and
two structural variables (pitch stiffness scale, flap coupling-mass scale) are inputs. Totals by
OpenMDAO's chain rule of the analytic partials agree with central FD of the whole group.
"""

from __future__ import annotations

import numpy as np
import pytest

from omase.om import problem_from_case
from omase_test_support import CASES

SPEC = dict(
    gains=[("flap_in", "pitch_rate"), ("flap_out", "pitch_rate")],
    dependent="flap_in",
    roll={"r": [-1.0, 0.0]},
    struct={"k_pitch": {"Ks": [[1, 1]]}, "flap_mass": {"Mc": [[0, 0], [1, 0], [0, 1], [1, 1]]}},
    loops=[(0, 0), (1, 0)],
)
OF = ["q_f", "omega_f", "FM", "gm_pos_db", "pm_pos_deg", "pm_neg_deg", "roll_moment", "J"]
WRT = ["G", "actuator_a", "actuator_omega", "actuator_zeta", "p_struct", "q_design"]


@pytest.fixture(scope="module")
def prob():
    return problem_from_case(CASES / "ase2.yaml", **SPEC)


@pytest.mark.parametrize("g_out,p_struct", [(0.015, [1.05, 0.9]), (-0.01, [0.95, 1.1]), (0.03, [1.0, 1.0])])
def test_totals_agree_with_central_differences(prob, g_out, p_struct):
    prob.set_val("G", np.array([[0.06], [g_out]]))
    prob.set_val("p_struct", p_struct)
    prob.run_model()
    # The roll requirement holds through the dependent gain at every point (Eq. 40).
    assert prob.get_val("roll_moment")[0] == pytest.approx(prob.model.ase.gains.options["L_req"], rel=1e-12)
    # Step 1e-4 relative to each variable: q_f is solved to ~1e-14, so smaller steps are noise-limited.
    data = prob.check_totals(
        of=OF, wrt=WRT, method="fd", form="central", step=1e-4, step_calc="rel_element", out_stream=None
    )
    worst = 0.0
    for (of, wrt), d in data.items():
        J, fd = np.atleast_2d(d["J_fwd"]), np.atleast_2d(d["J_fd"])
        if of == "roll_moment":  # held by the dependent gain: every total vanishes (Eq. 41)
            assert np.abs(J).max() < 1e-6 and np.abs(fd).max() < 1e-6, (wrt, J, fd)
            continue
        # Entry by entry, d(of_i)/d(wrt_j) against its own FD, with an absolute floor of 1e-9 of the output per
        # unit of the variable (round-off).
        y = np.abs(np.ravel(prob.get_val(of)))[:, None]
        x = np.maximum(np.abs(np.ravel(prob.get_val(wrt))), 1e-3)[None, :]
        ratio = np.abs(J - fd) / (np.abs(fd) + 1e-4 * y / x)
        worst = max(worst, float(ratio.max()))
    # Seen: 2.3e-7, 2.5e-6, 3.5e-7 at the three points (FD step 1e-4 truncation); limit 1e-5.
    assert worst < 1e-5, worst
    # Structure and control both matter: nonzero totals of q_f with respect to each group.
    for wrt in WRT[:-1]:
        assert np.abs(np.asarray(data["q_f", wrt]["J_fwd"])).max() > 0, wrt


def test_problem_without_spec_is_the_case_analysis():
    from omase.analysis import model_of
    from omase.case import load_case
    from omase.stability.flutter import flutter
    from omase.stability.margins import margins

    p = problem_from_case(CASES / "ase.yaml")
    p.run_model()
    case = load_case(CASES / "ase.yaml")
    m = model_of(case)
    fr = flutter(m, case.q_max)
    mr = margins(m, case.q_design)
    assert p.get_val("q_f")[0] == pytest.approx(fr.q_f, rel=1e-12)
    assert p.get_val("omega_f")[0] == pytest.approx(fr.omega_f, rel=1e-12)
    assert p.get_val("FM")[0] == pytest.approx((fr.q_f - case.q_design) / case.q_design, rel=1e-12)
    assert p.get_val("gm_pos_db")[0] == pytest.approx(mr.loops[0].gm_pos.value, rel=1e-12)
    assert p.get_val("pm_neg_deg")[0] == pytest.approx(mr.loops[0].pm_neg.value, rel=1e-12)
    assert p.get_val("J")[0] == pytest.approx(0.1 / p.get_val("FM")[0] + 1 / mr.loops[0].gm_pos.value, rel=1e-12)
    assert p.get_val("q_f", units="kPa")[0] == pytest.approx(fr.q_f / 1000)  # units on the outputs


def test_every_output_family_against_every_variable_family():
    """The coverage matrix on one design point where every output exists (ase2 at 60 kPa: the inner loop has GM+,
    GM-, PM+ and PM-; the outer one GM+, PM+ and PM-): q_f, omega_f, FM, the four margins, KS damping, KS margins,
    J, the roll moment and the disk margins (each loop, all at once, their KS minimum) against gains, actuators,
    sensors, structure and q_d, entry by entry with a step-size study (fd_check)."""
    from omase_test_support import fd_check

    p = problem_from_case(CASES / "ase2.yaml", q_design=60000.0, ks_damping={}, ks_margins={}, disk={}, **SPEC)
    p.set_val("G", np.array([[0.06], [0.015]]))
    p.run_model()
    of = ["q_f", "omega_f", "FM", "gm_pos_db", "gm_neg_db", "pm_pos_deg", "pm_neg_deg", "ks_damping", "ks_margins"]
    of += ["J", "roll_moment", "disk_alpha", "disk_alpha_multi", "disk_alpha_min"]
    for key in ("gm_pos_db", "gm_neg_db", "pm_pos_deg", "pm_neg_deg"):  # not saturated: the margin exists
        assert abs(p.get_val(key)[0]) < (40.0 if key.startswith("gm") else 180.0), key
    worst, report = fd_check(p, of, [*WRT, "sensor_c"])
    assert worst <= 1.0, report
