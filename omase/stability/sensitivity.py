"""Derivatives of flutter and margin quantities from one eigen-solution (Eq. 15-19, 31-39).

Every derivative of an output at a critical point is a real linear function of the complex
eigenvalue derivatives ``dlambda/dp`` (:func:`omase.statespace.eigen_derivatives`), so one
eigen-triplet serves every design variable.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..statespace import ASEModel, EigenDerivatives, pencil_partials

GROUPS = ("G", "Ms", "Ks", "Bs", "Mc", "a", "omega", "zeta", "sensor", "law")


@dataclass
class Derivatives:
    """Real derivatives of one output with respect to every design variable group.

    ``G`` (na, ns); ``Ms, Ks, Bs`` (n, n); ``Mc`` (n, nc); ``a, omega, zeta`` (na,) per actuator;
    ``sensor`` (ns, n) sensor-row entries; ``law`` the filter parameters of a dynamic law (empty for a static
    one); ``q_design`` where the output depends on it.
    """

    G: np.ndarray
    Ms: np.ndarray
    Ks: np.ndarray
    Bs: np.ndarray
    Mc: np.ndarray
    a: np.ndarray
    omega: np.ndarray
    zeta: np.ndarray
    sensor: np.ndarray
    law: np.ndarray = None  # per filter parameter of a dynamic law (ControlLaw.parameters order)
    q_design: float | None = None


def map_derivatives(d: EigenDerivatives, f: Callable[[np.ndarray], np.ndarray]) -> Derivatives:
    """Apply a real linear map ``f`` of dlambda/dp to every group."""
    return Derivatives(*(np.asarray(f(getattr(d, g)), float) for g in GROUPS))


def flutter_q_derivatives(d: EigenDerivatives) -> Derivatives:
    """dq_f/dp = -Re(dlambda/dp) / Re(dlambda/dq) (Eq. 18)."""
    return map_derivatives(d, lambda v: -np.real(v) / d.q.real)


def flutter_omega_derivatives(d: EigenDerivatives) -> Derivatives:
    """domega_f/dp = Im(dlambda/dq) dq_f/dp + Im(dlambda/dp) (Eq. 19)."""
    return map_derivatives(d, lambda v: d.q.imag * (-np.real(v) / d.q.real) + np.imag(v))


def named(d: Derivatives, model: ASEModel, structural: bool = True) -> dict[str, float]:
    """Flatten to the CLI names of docs/conventions.md.

    ``G[i,j]``, ``actuator[<surface>].a|omega|zeta``, ``struct[<name>]`` for a case's declared
    structural design variables, else ``struct[Ms[k,l]]`` (and Ks, Bs, Mc; entries that are
    nonzero in the model, i.e. the structural pattern), ``sensor[<name>].c[k]``, the filter parameters
    ``law[<loop>].<block>.<param>`` of a dynamic law and ``q_design``.
    """
    out: dict[str, float] = {}
    for i in range(d.G.shape[0]):
        for j in range(d.G.shape[1]):
            out[f"G[{i},{j}]"] = float(d.G[i, j])
    for i, act in enumerate(model.actuators):
        for p in ("a", "omega", "zeta"):
            out[f"actuator[{act.surface}].{p}"] = float(getattr(d, p)[i])
    if structural and model.design is not None:
        # Declared design variables (Eq. 25-26): dp_i = sum(dMs_i * d/dMs) + sum(dKs_i * d/dKs) + ...
        des = model.design
        vals = (
            np.einsum("ikl,kl->i", des["dMs"], d.Ms)
            + np.einsum("ikl,kl->i", des["dKs"], d.Ks)
            + np.einsum("ikl,kl->i", des["dMc"], d.Mc)
        )
        for name, v in zip(des["names"], vals):
            out[f"struct[{name}]"] = float(v)
    elif structural:
        for name in ("Ms", "Ks", "Bs", "Mc"):
            mat = getattr(model, name)
            for k, l in zip(*np.nonzero(mat)):
                out[f"struct[{name}[{k},{l}]]"] = float(getattr(d, name)[k, l])
    for j, s in enumerate(model.sensors):
        for k in range(model.n):
            out[f"sensor[{s.name}].c[{k}]"] = float(d.sensor[j, k])
        # Sensor location (Eq. 30): the modal row moves with the sensor, d/dp = sum_k d/dc_k dc_k/dp.
        for coord, row in (s.modal_d or {}).items():
            out[f"sensor[{s.name}].{coord}"] = float(d.sensor[j] @ row)
    if model.law is not None and d.law is not None:
        acts, sens = [a.surface for a in model.actuators], [x.name for x in model.sensors]
        for k, (name, _, _) in enumerate(model.law.parameters(acts, sens)):
            out[name] = float(d.law[k])
    if d.q_design is not None:
        out["q_design"] = float(d.q_design)
    return out


def from_pencil(dp: dict, model: ASEModel) -> Derivatives:
    """Real derivatives of an output given with respect to the pencil arrays (``E0, F0, B, Cv, Ca``), ``G`` and
    ``q`` (``q`` taken as ``q_design``), chained to every design variable group by
    :func:`omase.statespace.pencil_partials` (the chain rule the OpenMDAO components use)."""
    shapes = {
        "Ms": model.Ms.shape,
        "Ks": model.Ks.shape,
        "Bs": model.Bs.shape,
        "Mc": model.Mc.shape,
        "actuator_a": (model.n_act,),
        "actuator_omega": (model.n_act,),
        "actuator_zeta": (model.n_act,),
        "sensor_c": (model.n_sens, model.n),
        "law": (0,),
    }
    if model.law is not None and model.law.loops:
        acts, sens = [a.surface for a in model.actuators], [s.name for s in model.sensors]
        shapes["law"] = (len(model.law.parameters(acts, sens)),)
    acc = {k: np.zeros(int(np.prod(s))) for k, s in shapes.items()}
    for (arr, inp), (rows, cols, vals) in pencil_partials(model).items():
        np.add.at(acc[inp], cols, np.asarray(dp[arr]).ravel()[rows] * np.real(vals))
    g = {k: acc[k].reshape(shapes[k]) for k in acc}
    return Derivatives(
        np.asarray(dp["G"], float),
        g["Ms"],
        g["Ks"],
        g["Bs"],
        g["Mc"],
        g["actuator_a"],
        g["actuator_omega"],
        g["actuator_zeta"],
        g["sensor_c"],
        g["law"],
        q_design=float(dp["q"]),
    )
