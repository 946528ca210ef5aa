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
# evaluations of the eigen-solution per array instead of two per entry, and a derivative the sensitive entries
# dominate, so the solver's round-off (about 1e-14 of q_f) stays below the default tolerance. The arrays travel at
# their pattern (omase.om.statespace.PencilInterface), whose entries differ in size by many orders (stiffness 1e7,
# mass 1e-1, actuator gains a omega^2 1e6-1e8), so the steps are a measured window on the README problem (ase2,
# 14 states, SI; every component within OpenMDAO's default 1e-6, two seeds): E0 and F0 absolute 1e-5 (3e-9, right
# for the dense arrays, now leaves omega_f 2e-2 off on round-off; 1e-6 leaves PM- 4e-6 off); B and Cv relative 1e-6
# of their mean entry (absolute 1e-6 on B moved the KS damping by round-off only; absolute 3e-8 on Cv 1e-5 off).
EIG_STEPS = {
    "E0": 1e-5,
    "F0": 1e-5,
    "B": (1e-6, "rel_avg"),
    "Cv": (1e-6, "rel_avg"),
    "Ca": 1e-10,
    "G": 3e-7,
}


def declare_eig_checks(comp: om.ExplicitComponent, model: ASEModel, steps: dict[str, float] | None = None) -> None:
    """check_partials defaults for eigen-based outputs: central FD (complex step is wrong through eig,
    docs/libraries.md), directional with the steps of ``EIG_STEPS`` (absolute, or ``(step, step_calc)``;
    ``steps`` overrides some) for the
    pencil arrays and G, relative 1e-7 for ``q_design`` (never zero: it is refused; the same in Pa and psi)."""
    steps = EIG_STEPS | (steps or {})
    names = comp._var_rel_names["input"]
    for wrt, h in steps.items():
        h, calc = h if isinstance(h, tuple) else (h, "abs")
        # The pencil inputs that exist have entries (PencilInterface.names); G has none in an open-loop model.
        if wrt in names and (wrt != "G" or np.size(model.G)):
            comp.set_check_partial_options(
                wrt=wrt, method="fd", form="central", step=h, step_calc=calc, directional=True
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
