"""Generate the Goland wing case (omase-case/1): beam finite elements and strip-theory aerodynamics.

    python cases/goland/generate.py

Clean Goland wing (docs/benchmarks.md section 3): half-span 6.096 m, chord 1.8288 m, elastic axis at 33 %
chord, centre of gravity at 43 %, EI = 9.77e6 N m^2, GJ = 0.99e6 N m^2, 35.71 kg/m, I_alpha = 8.64 kg m;
cantilever, 40 elements, 6 modes (mass-normalised: Ms = I, Ks = diag(omega^2)). Strip theory
(Theodorsen per strip). Structural design variables: the EI and GJ scale of every element
(``structure.design``, Eq. 25-26 in the fixed modal basis). With PanelAero (extra ``dlm``) also
``goland_dlm.yaml``: the same structure with doublet-lattice aerodynamics (8 x 24 panels, Mach 0).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from omase.aero.strip import strip_gaf
from omase.case import Case, load_case, save_case
from omase.fits import fit_case, save_fit
from omase.structure.beam import Beam, assemble, modal_analysis

HERE = Path(__file__).resolve().parent
SPAN, CHORD, EA, CG = 6.096, 1.8288, 0.33, 0.43
EI, GJ, MASS, I_ALPHA = 9.77e6, 0.99e6, 35.71, 8.64
N_EL, N_MODES = 40, 6
B = CHORD / 2
A = (EA - 0.5) * 2  # elastic axis in semichords from mid-chord
# Up to k = 5: every root must lie inside the tables for the exact check to cover it; the sixth mode (603 rad/s)
# has k = 2.5 at the matched sweeps' V_max and k = 4.0 at the fixed V = 140 m/s.
K_TABLE = np.r_[
    [0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.7, 0.8, 1.0, 1.2, 1.5, 2.0],
    [2.5, 3.0, 4.0, 5.0],
]


def beam() -> Beam:
    return Beam.uniform(SPAN, N_EL, EI, GJ, MASS, (CG - EA) * CHORD, I_ALPHA)


def goland() -> Case:
    bm = beam()
    K, M, parts = assemble(bm)
    md = modal_analysis(bm, N_MODES, K, M)
    phi = md.phi
    red = [phi.T @ P @ phi for P in parts["EI"] + parts["GJ"]]
    names = [f"EI_{e}" for e in range(N_EL)] + [f"GJ_{e}" for e in range(N_EL)]
    Ks = phi.T @ K @ phi
    Ms = phi.T @ M @ phi
    design = {
        "names": np.array(names),
        "Ms0": Ms,
        "Ks0": Ks - np.sum(red, axis=0),
        "Mc0": np.zeros((N_MODES, 0)),
        "dMs": np.zeros((len(names), N_MODES, N_MODES)),
        "dKs": np.array(red),
        "dMc": np.zeros((len(names), N_MODES, 0)),
    }
    Q = strip_gaf(bm, phi, K_TABLE, B, A)
    return Case(
        name="Goland wing (beam FE, strip theory)",
        units="SI",
        b=B,
        V=140.0,
        Ms=Ms,
        Ks=Ks,
        Bs=np.zeros((N_MODES, N_MODES)),
        Mc=np.zeros((N_MODES, 0)),
        k=K_TABLE.copy(),
        Qs=Q,
        Qc=np.zeros((K_TABLE.size, N_MODES, 0), complex),
        modes=[f"mode {i + 1}" for i in range(N_MODES)],
        rfa={"method": "minimum-state", "auto": True},
        q_max=30000.0,
        density=1.225,
        densities=[1.02],  # the literature's second density (docs/benchmarks.md section 3): the fit serves both
        design=design,
    )


# Zone design (issue: structure beyond the fixed basis): the EI and GJ scale of ZONES spanwise zones (0.5..2), in
# the multi-design modal basis of N_BASIS vectors (omase.structure.basis; docs/structure.md). Its higher vectors
# reach 9000 rad/s (k = 59 at 140 m/s): strip theory is tabulated to k = 60 for them (K_TABLE_HIGH).
ZONES, N_BASIS = 4, 20
K_TABLE_HIGH = np.r_[K_TABLE, 7.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0]


def zone_beam(p: np.ndarray) -> Beam:
    """The FE beam at zone design variables ``p = (EI scale of zones 1..ZONES, GJ scale of zones 1..ZONES)``."""
    bm = beam()
    z = np.arange(N_EL) * ZONES // N_EL
    p = np.asarray(p, float)
    return Beam(bm.y, bm.EI * p[:ZONES][z], bm.GJ * p[ZONES:][z], bm.m, bm.x_cg, bm.I_alpha, bm.bc)


def design_basis(n_basis: int = N_BASIS):
    """The multi-design basis of the zone variables: the lowest N_MODES modes of the baseline, of each zone's EI
    and GJ at 0.5 and 2 and of all at 0.5 and at 2 (19 designs)."""
    from omase.structure.basis import multi_design_basis, sample_designs

    p0 = np.ones(2 * ZONES)
    designs = sample_designs(p0, 0.5 * p0, 2.0 * p0)
    K, M, _ = assemble(beam())
    return multi_design_basis([modal_analysis(zone_beam(p), N_MODES).phi for p in designs], K, M, n_basis, designs)


DLM_MESH = (8, 24)  # chordwise x spanwise panels on the half wing


def dlm_modes(bm: Beam, phi: np.ndarray):
    """Deflection up and chordwise slope of the beam modes at aerodynamic points (beam spline:
    z = w(y) - (x - x_EA) phi(y), dz/dx = -phi(y))."""
    from omase.structure.beam import interpolate

    x_ea = EA * CHORD

    def modes(P):
        z = np.zeros((len(P), phi.shape[1]))
        dz = np.zeros_like(z)
        for i, (x, y, _) in enumerate(P):
            it = interpolate(bm, phi, min(max(y, 0.0), SPAN), x - x_ea)
            z[i], dz[i] = it["z"], it["dz_dx"]
        return z, dz

    return modes


def goland_dlm(mesh: tuple[int, int] = DLM_MESH, cache_dir: Path | None = HERE / ".dlm-cache") -> Case:
    """The Goland wing with doublet-lattice aerodynamics (PanelAero, Mach 0, wall-mounted: symmetric)."""
    from omase.aero.dlm import dlm_gaf, trapezoid_grid

    case = goland()
    bm = beam()
    phi = modal_analysis(bm, N_MODES).phi
    grid = trapezoid_grid(SPAN, CHORD, CHORD, 0.0, mesh[0], mesh[1])
    case.Qs = dlm_gaf(grid, dlm_modes(bm, phi), K_TABLE, B, 0.0, symmetric=True, cache_dir=cache_dir)
    case.name = f"Goland wing (beam FE, doublet lattice {mesh[0]} x {mesh[1]} panels, Mach 0)"
    case.rfa = {"method": "minimum-state", "auto": True}
    case.V, case.density, case.densities = 170.0, 1.02, [1.225]
    return case


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else HERE
    path = save_case(goland(), out / "goland.yaml")
    case = load_case(path)
    fit = save_fit(case, fit_case(case))
    print(f"wrote {path}, its design variables and its RFA fit {fit.name}")
    try:
        dpath = save_case(goland_dlm(), out / "goland_dlm.yaml")
    except Exception as exc:  # PanelAero is the optional extra `dlm`
        print(f"doublet-lattice case not written: {exc}")
    else:
        dcase = load_case(dpath)
        print(f"wrote {dpath} and its RFA fit {save_fit(dcase, fit_case(dcase)).name}")
    from omase.plots import beam_mode_shapes

    bm = beam()
    print("FE natural frequencies [rad/s]:", ", ".join(f"{w:.5g}" for w in modal_analysis(bm, N_MODES).omega))
    png = beam_mode_shapes(
        bm,
        modal_analysis(bm, N_MODES),
        HERE.parents[1] / "reports" / "goland" / "goland-modes.png",
        title="Goland wing: cantilever modes (40 beam elements)",
    )
    print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
