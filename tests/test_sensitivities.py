"""Every analytic derivative against central finite differences of the full solver.

Outputs: q_f, omega_f (Eq. 18-19) and every existing margin (Eq. 31-39). Variables: every gain
(Eq. 28), actuator a, omega, zeta (Eq. 29), every nonzero entry of Ms, Ks, Bs, Mc (Eq. 24) and
every sensor-row entry (Eq. 30), and q_design for the margins. Each finite difference re-runs the
whole analysis (sweep, tracking, Newton refinement) at perturbed inputs.
"""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest

from omase.analysis import MARGIN_KEYS, sensitivities
from omase.case import Sensor
from omase.stability.flutter import flutter
from omase.stability.margins import margins

Q_MAX = 3e5
Q_D = 40000.0
REL = 1e-5
STEP = 1e-5


def outputs(model, q_d=Q_D):
    """q_f, omega_f, all margins and the disk margins of a model, by the full solver."""
    from omase.stability.disk import disk_analysis

    fr = flutter(model, Q_MAX)
    out = {"q_f": fr.q_f, "omega_f": fr.omega_f}
    for lp in margins(model, q_d).loops:
        for key, name in MARGIN_KEYS:
            out[f"{name}[{lp.i},{lp.j}]"] = getattr(lp, key).value
    dres = disk_analysis(model, q_d)
    for d in dres.loops:
        out[f"disk_alpha[{d.loop},{dres.sensors[d.loop][0]}]"] = d.alpha
    if dres.multi is not None:
        out["disk_alpha"] = dres.multi.alpha
    return out


def perturbed(model, name, h):
    """(model, q_d) with variable ``name`` changed by h, and the variable's scale."""
    if name == "q_design":
        return model, Q_D + h
    if m := re.fullmatch(r"G\[(\d+),(\d+)\]", name):
        G = model.G.copy()
        G[int(m[1]), int(m[2])] += h
        return model.with_(G=G), Q_D
    if m := re.fullmatch(r"actuator\[(\w+)\]\.(a|omega|zeta)", name):
        acts = [copy.copy(a) for a in model.actuators]
        i = [a.surface for a in acts].index(m[1])
        setattr(acts[i], m[2], getattr(acts[i], m[2]) + h)
        return model.with_(actuators=acts), Q_D
    if m := re.fullmatch(r"struct\[(Ms|Ks|Bs|Mc)\[(\d+),(\d+)\]\]", name):
        M = getattr(model, m[1]).copy()
        M[int(m[2]), int(m[3])] += h
        return model.with_(**{m[1]: M}), Q_D
    if m := re.fullmatch(r"sensor\[(\w+)\]\.c\[(\d+)\]", name):
        sens = [Sensor(s.name, s.kind, s.modal.copy()) for s in model.sensors]
        j = [s.name for s in sens].index(m[1])
        sens[j].modal[int(m[2])] += h
        return model.with_(sensors=sens), Q_D
    raise KeyError(name)


def scale_of(model, name):
    if name == "q_design":
        return Q_D
    if name.startswith("G["):
        return np.abs(model.G).max()
    if m := re.fullmatch(r"actuator\[(\w+)\]\.(a|omega|zeta)", name):
        return getattr(model.actuators[[a.surface for a in model.actuators].index(m[1])], m[2])
    if m := re.fullmatch(r"struct\[(Ms|Ks|Bs|Mc)\[.*", name):
        return np.abs(getattr(model, m[1])).max()
    return max(np.abs(s.modal).max() for s in model.sensors)


def value_of(model, name):
    mp, qp = perturbed(model, name, 0.0)
    if name == "q_design":
        return qp
    a, _ = perturbed(model, name, 1.0)
    for attr in ("G", "Ms", "Ks", "Bs", "Mc"):
        diff = getattr(a, attr) - getattr(model, attr)
        if np.any(diff):
            return getattr(model, attr)[diff != 0][0]
    for x, y in zip(a.actuators, model.actuators):
        for p in ("a", "omega", "zeta"):
            if getattr(x, p) != getattr(y, p):
                return getattr(y, p)
    for x, y in zip(a.sensors, model.sensors):
        if np.any(x.modal != y.modal):
            return y.modal[x.modal != y.modal][0]
    raise KeyError(name)


def step_scale(model, name):
    """FD step scale: the variable's own size, or its group's size where it is zero."""
    v = abs(value_of(model, name))
    return v if v > 0 else scale_of(model, name)


def check_all(model):
    analytic = sensitivities(model, Q_MAX, Q_D)
    names = list(analytic["d"]["q_f"])
    worst = 0.0
    report = []
    for name in names:
        h = STEP * step_scale(model, name)
        mp, qp = perturbed(model, name, h)
        mm, qm = perturbed(model, name, -h)
        up, dn = outputs(mp, qp), outputs(mm, qm)
        for out, d in analytic["d"].items():
            if name not in d:
                continue
            fd = (up[out] - dn[out]) / (2 * h)
            # Floor: derivatives tiny against the largest of the same output and variable kind.
            kind = name.split("[")[0]
            peak = max(abs(v) * scale_of(model, n) for n, v in d.items() if n.split("[")[0] == kind) / scale_of(
                model, name
            )
            err = abs(d[name] - fd) / max(abs(fd), 1e-3 * peak)
            worst = max(worst, err)
            report.append((err, out, name, d[name], fd))
    report.sort(reverse=True)
    assert worst <= REL, "\n".join(f"{e:.2e} d{o}/d{n}: analytic {a:.8e} fd {f:.8e}" for e, o, n, a, f in report[:8])
    return names, analytic


@pytest.fixture(scope="module")
def damped_two_loop(ase_model_two_sensors):
    return ase_model_two_sensors.with_(
        Bs=np.diag([2.0 * 0.01 * 50.0, 2.0 * 0.01 * 100.0]) * np.diag(ase_model_two_sensors.Ms)
    )


def test_every_derivative_matches_central_differences(damped_two_loop):
    names, analytic = check_all(damped_two_loop)
    # What was checked: every gain, actuator parameter, structural entry and sensor entry.
    assert {
        "G[0,0]",
        "G[0,1]",
        "actuator[flap].a",
        "actuator[flap].omega",
        "actuator[flap].zeta",
        "struct[Ms[0,1]]",
        "struct[Ks[1,1]]",
        "struct[Bs[0,0]]",
        "struct[Mc[1,0]]",
        "sensor[plunge_rate].c[0]",
        "sensor[pitch_rate].c[1]",
    } <= set(names)
    margin_outputs = [o for o in analytic["d"] if o not in ("q_f", "omega_f")]
    assert {"gm_pos_db[0,0]", "pm_pos_deg[0,0]", "pm_neg_deg[0,0]", "gm_pos_db[0,1]"} <= set(margin_outputs)
    assert all("q_design" in analytic["d"][o] for o in margin_outputs)


def test_derivatives_with_an_acceleration_sensor(ase_model):
    model = ase_model.with_(
        sensors=ase_model.sensors + [Sensor("plunge_acc", "acceleration", np.array([1.0, 0.3]))],
        G=np.array([[0.03, 0.0002]]),
    )
    names, analytic = check_all(model)
    assert "sensor[plunge_acc].c[1]" in names and "gm_pos_db[0,1]" in analytic["d"]
