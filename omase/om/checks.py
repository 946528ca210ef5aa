"""check_partials defaults of the omase components, so that a plain ``check_partials()`` does the right thing."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..statespace import ASEModel


def declare_cs_checks(comp: om.ExplicitComponent) -> None:
    """Complex step for every input: the component is linear algebra without eig, so complex step is exact
    to round-off (OpenMDAO's own default is forward FD). Needs ``setup(force_alloc_complex=True)``."""
    comp.set_check_partial_options(wrt="*", method="cs")


def declare_eig_checks(comp: om.ExplicitComponent, model: ASEModel, floors: dict[str, float] | None = None) -> None:
    """check_partials defaults for eigen-based outputs: central FD (complex step is wrong through
    eig, docs/libraries.md), steps of 1e-7 relative to each entry, with a floor per array for entries that are
    zero (``floors`` overrides some). Zero entries of the kinematic rows can be extremely sensitive (a root
    reaches the axis), so E0, F0 and G floors are small; B's zero entries are insensitive and need a floor near
    its size. ``q_design`` is never zero (it is refused), so its step is always relative: the same in Pa and psi."""
    from .statespace import pencil_shapes  # statespace.py itself uses declare_cs_checks

    B = np.abs(model.pencil().B)
    floors = {
        "E0": 1e-9,
        "F0": 1e-9,
        "B": 1e-12 * max(B.max() if B.size else 0.0, 1.0),
        "Cv": 1e-9,
        "Ca": 1e-11,
        "G": 1e-9,
        "q_design": 1e-300,
    } | (floors or {})
    sizes = {**{k: int(np.prod(s)) for k, s in pencil_shapes(model).items()}, "G": int(np.size(model.G)), "q_design": 1}
    for wrt, floor in floors.items():
        if wrt in comp._var_rel_names["input"] and sizes.get(wrt, 1) > 0:
            comp.set_check_partial_options(
                wrt=wrt, method="fd", form="central", step=1e-7, step_calc="rel_element", minimum_step=floor
            )
