"""check_partials defaults of the omase components, so that a plain ``check_partials()`` does the right thing."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..statespace import ASEModel


def declare_cs_checks(comp: om.ExplicitComponent) -> None:
    """Complex step for every input: the component is linear algebra without eig, so complex step is exact
    to round-off (OpenMDAO's own default is forward FD). Needs ``setup(force_alloc_complex=True)``."""
    comp.set_check_partial_options(wrt="*", method="cs")


# Directional central differences, one random direction per pencil array (OpenMDAO's directional check): two
# evaluations of the eigen-solution per array instead of two per entry (7 s instead of 262 s for a plain
# check_partials of the README problem), and a derivative the sensitive entries dominate, so the solver's round-off
# (about 1e-14 of q_f) stays below the default tolerance. The absolute steps are a measured window on the README
# problem (ase2, 14 states, SI): 1e-9 on E0/F0 fails on noise in B, 1e-8 on Ca fails on truncation; these pass at
# OpenMDAO's default 1e-6 for every component and every seed tried (5 of 5).
EIG_STEPS = {"E0": 3e-9, "F0": 3e-9, "B": 1e-6, "Cv": 3e-9, "Ca": 1e-10, "G": 3e-7}


def declare_eig_checks(comp: om.ExplicitComponent, model: ASEModel, steps: dict[str, float] | None = None) -> None:
    """check_partials defaults for eigen-based outputs: central FD (complex step is wrong through eig,
    docs/libraries.md), directional with the absolute steps of ``EIG_STEPS`` (``steps`` overrides some) for the
    pencil arrays and G, relative 1e-7 for ``q_design`` (never zero: it is refused; the same in Pa and psi)."""
    from .statespace import pencil_shapes  # statespace.py itself uses declare_cs_checks

    steps = EIG_STEPS | (steps or {})
    sizes = {**{k: int(np.prod(s)) for k, s in pencil_shapes(model).items()}, "G": int(np.size(model.G))}
    names = comp._var_rel_names["input"]
    for wrt, h in steps.items():
        if wrt in names and sizes.get(wrt, 1) > 0:
            comp.set_check_partial_options(
                wrt=wrt, method="fd", form="central", step=h, step_calc="abs", directional=True
            )
    if "q_design" in names:
        comp.set_check_partial_options(wrt="q_design", method="fd", form="central", step=1e-7, step_calc="rel_element")


def check_inputs(comp: om.ExplicitComponent, inputs, names) -> None:
    """Refuse what cannot be analysed with an AnalysisError naming the input (a driver then backs off): NaN or
    infinite entries, a design dynamic pressure that is not positive."""
    for n in names:
        v = np.asarray(inputs[n])
        if v.size and not np.all(np.isfinite(v)):
            what = "is not set (NaN): connect it or set it" if np.all(np.isnan(v)) else "has NaN or infinite entries"
            raise om.AnalysisError(f"{comp.pathname}: input {n!r} {what}")
    if "q_design" in names:
        q = float(np.real(inputs["q_design"][0]))
        if not q > 0:
            raise om.AnalysisError(f"{comp.pathname}: input 'q_design' must be positive, got {q:g}")
