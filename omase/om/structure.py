"""Structural components: modification in a fixed modal basis (Eq. 25-26), or given generalized matrices."""

from __future__ import annotations

import numpy as np
import openmdao.api as om

from ..structure.modification import ModalBasis, modal_damping, modal_damping_derivatives, modified_matrices
from .checks import declare_cs_checks


class StructuralModificationComp(om.ExplicitComponent):
    """Design variables ``p_struct`` (gauges, stiffness scales, lumped masses) -> ``Ms, Ks, Mc``.

    Linear in ``p_struct`` by Eq. 26, so the partials are the constant reduced matrices of Eq. 25,
    declared once with their sparsity. With the basis's ``zeta`` the structural damping follows the structure:
    the output ``Bs``, modal damping ``zeta`` of the modes at ``p_struct``
    (:func:`omase.structure.modification.modal_damping`), with its analytic partials (dense: n x n by nv).
    """

    def initialize(self):
        self.options.declare("basis", types=ModalBasis, recordable=False, desc="reduced design-variable matrices")

    def setup(self):
        b = self.options["basis"]
        n, nc, nv = b.Ms0.shape[0], b.Mc0.shape[1], b.n_vars
        self.add_input("p_struct", val=np.ones(nv), desc=f"structural design variables: {', '.join(b.names)}")
        self.add_output("Ms", shape=(n, n), desc="generalized mass matrix")
        self.add_output("Ks", shape=(n, n), desc="generalized stiffness matrix")
        self.add_output("Mc", shape=(n, nc), desc="structure/control-mode coupling mass")
        self.add_output("mass_struct", val=b.mass0, desc="structural mass (basis mass0 + sum p_i dmass_i)")
        cols = np.flatnonzero(b.dmass)
        if cols.size:
            self.declare_partials("mass_struct", "p_struct", rows=np.zeros_like(cols), cols=cols, val=b.dmass[cols])
        for name, d in (("Ms", b.dMs), ("Ks", b.dKs), ("Mc", b.dMc)):
            flat = d.reshape(nv, -1).T  # (n_entries, nv)
            rows, cols = np.nonzero(flat)
            if rows.size:  # a matrix no variable touches has no partials to declare
                self.declare_partials(name, "p_struct", rows=rows, cols=cols, val=flat[rows, cols])
        declare_cs_checks(self)
        if b.zeta is not None:
            self.add_output(
                "Bs", shape=(n, n), desc=f"structural damping: modal damping {b.zeta:g} of the current modes"
            )
            self.declare_partials("Bs", "p_struct")
            # Through a Cholesky factor and a symmetric eigen-solution complex step is wrong: central differences.
            self.set_check_partial_options(wrt="p_struct", method="fd", form="central", step=1e-6)

    def compute(self, inputs, outputs):
        b = self.options["basis"]
        outputs["Ms"], outputs["Ks"], outputs["Mc"] = modified_matrices(b, inputs["p_struct"])
        outputs["mass_struct"] = b.mass(inputs["p_struct"])
        if b.zeta is not None:
            outputs["Bs"] = modal_damping(outputs["Ms"].real, outputs["Ks"].real, b.zeta)

    def compute_partials(self, inputs, partials):
        b = self.options["basis"]
        if b.zeta is not None:
            Ms, Ks, _ = modified_matrices(b, inputs["p_struct"].real)
            d = modal_damping_derivatives(Ms, Ks, b.zeta, b.dMs, b.dKs)  # (nv, n, n)
            partials["Bs", "p_struct"] = d.reshape(b.n_vars, -1).T


class GeneralizedStructureComp(om.ExplicitComponent):
    """Pass-through for cases given as generalized matrices: ``Ms_gen, Ks_gen, Mc_gen`` -> ``Ms, Ks, Mc``.

    The inputs default to the option ``values`` (the case's matrices); without it they are NaN until set, and
    the stability components refuse them by name: no default can pass for a structure."""

    def initialize(self):
        self.options.declare("n", types=int, desc="generalized coordinates")
        self.options.declare("nc", types=int, desc="control modes")
        self.options.declare(
            "values",
            types=dict,
            default=None,
            allow_none=True,
            recordable=False,
            desc="{'Ms': ..., 'Ks': ..., 'Mc': ...}: the inputs' defaults (default: NaN, to be set)",
        )

    def setup(self):
        n, nc = self.options["n"], self.options["nc"]
        vals = self.options["values"] or {}
        for name, shape in (("Ms", (n, n)), ("Ks", (n, n)), ("Mc", (n, nc))):
            v = vals.get(name)
            val = np.full(shape, np.nan) if v is None else np.asarray(v, float).reshape(shape)
            self.add_input(f"{name}_gen", val=val, desc=f"given {name}")
            self.add_output(name, shape=shape, desc=f"generalized {name}")
            size = int(np.prod(shape))
            if size:  # an open-loop model has no control modes (Mc is n x 0)
                self.declare_partials(name, f"{name}_gen", rows=np.arange(size), cols=np.arange(size), val=1.0)
        declare_cs_checks(self)

    def compute(self, inputs, outputs):
        for name in ("Ms", "Ks", "Mc"):
            outputs[name] = inputs[f"{name}_gen"]
