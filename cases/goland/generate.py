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


# Zone design (structure beyond the fixed basis, docs/structure.md): the EI and GJ scale of ZONES spanwise zones
# (0.5..2), in the multi-design modal basis of N_BASIS vectors (omase.structure.basis). The material that carries
# them is part of the section: SHARE_EI of the mass and pitch inertia goes with EI (spar caps), SHARE_GJ with GJ
# (skin), so a stiffer zone is heavier. The basis's higher vectors reach 9000 rad/s (k = 59 at 140 m/s): strip theory
# is tabulated to k = 60 for them (K_TABLE_HIGH).
ZONES, N_BASIS = 4, 20
SHARE_EI, SHARE_GJ = 0.15, 0.15
ZONE_P0, ZONE_LOWER, ZONE_UPPER = np.ones(2 * ZONES), np.full(2 * ZONES, 0.5), np.full(2 * ZONES, 2.0)
K_TABLE_HIGH = np.r_[K_TABLE, 7.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0]
# The structure study's design dynamic pressure: V_d = 121.2 m/s at sea level; FM >= 0.44 is V_f >= 1.2 V_d
# (q_f >= 12960 Pa against the baseline's 11540 Pa, strip theory).
Q_DESIGN_ZONE = 9000.0
DESIGN_MODES = 6  # the modes of the design-mode path (omase.structure.design_modes)


def zone_of(e: int) -> int:
    return e * ZONES // N_EL


def zone_beam(p: np.ndarray) -> Beam:
    """The FE beam at zone design variables ``p = (EI scale of zones 1..ZONES, GJ scale of zones 1..ZONES)``,
    with the mass and pitch inertia of the material that carries them."""
    bm = beam()
    z = np.array([zone_of(e) for e in range(N_EL)])
    p = np.asarray(p, float)
    fm = 1.0 + SHARE_EI * (p[:ZONES][z] - 1.0) + SHARE_GJ * (p[ZONES:][z] - 1.0)
    return Beam(bm.y, bm.EI * p[:ZONES][z], bm.GJ * p[ZONES:][z], bm.m * fm, bm.x_cg, bm.I_alpha * fm, bm.bc)


def design_basis(n_basis: int = N_BASIS):
    """The multi-design basis of the zone variables: the lowest N_MODES modes of the baseline, of each zone's EI
    and GJ at 0.5 and 2 and of all at 0.5 and at 2 (19 designs)."""
    from omase.structure.basis import multi_design_basis, sample_designs

    designs = sample_designs(ZONE_P0, ZONE_LOWER, ZONE_UPPER)
    K, M, _ = assemble(beam())
    return multi_design_basis([modal_analysis(zone_beam(p), N_MODES).phi for p in designs], K, M, n_basis, designs)


def zone_design(phi: np.ndarray) -> dict:
    """The zone variables (Eq. 25-26) in the fixed basis ``phi``: the ``structure.design`` arrays with the design
    point, bounds and structural mass (mass0 + p . dmass, the beam's mass)."""
    bm = beam()
    _, _, parts = assemble(bm)
    n = phi.shape[1]
    dK, dM, dmass = [], [], []
    for kind, share in (("EI", SHARE_EI), ("GJ", SHARE_GJ)):
        for zz in range(ZONES):
            mask = np.array([float(zone_of(e) == zz) for e in range(N_EL)])
            dK.append(sum(parts[kind][e] for e in range(N_EL) if mask[e]))
            zb = Beam(bm.y, bm.EI, bm.GJ, share * bm.m * mask, bm.x_cg, share * bm.I_alpha * mask, bm.bc)
            dM.append(assemble(zb)[1])
            dmass.append(float(np.sum(zb.m * np.diff(zb.y))))
    K, M, _ = assemble(zone_beam(ZONE_P0))
    K0 = K - sum(p * d for p, d in zip(ZONE_P0, dK))
    M0 = M - sum(p * d for p, d in zip(ZONE_P0, dM))
    mass = float(np.sum(bm.m * np.diff(bm.y)))
    return {
        "names": np.array([f"{kind}_zone_{z + 1}" for kind in ("EI", "GJ") for z in range(ZONES)]),
        "Ms0": phi.T @ M0 @ phi,
        "Ks0": phi.T @ K0 @ phi,
        "Mc0": np.zeros((n, 0)),
        "dMs": np.array([phi.T @ d @ phi for d in dM]),
        "dKs": np.array([phi.T @ d @ phi for d in dK]),
        "dMc": np.zeros((len(dK), n, 0)),
        "p0": ZONE_P0.copy(),
        "lower": ZONE_LOWER.copy(),
        "upper": ZONE_UPPER.copy(),
        "mass0": np.array(mass - float(ZONE_P0 @ np.array(dmass))),
        "dmass": np.array(dmass),
    }


def goland_structure(basis=None) -> Case:
    """The Goland wing in the zone variables' multi-design basis (``design_basis``): its generalized matrices, the
    strip-theory tables of its 20 vectors to k = 60 and the zone design arrays; the design dynamic pressure of the
    structure study. Its fit is made per design cycle in the design modes (cases/goland/study_structure.py)."""
    basis = design_basis() if basis is None else basis
    phi = basis.Psi
    n = phi.shape[1]
    K, M, _ = assemble(beam())
    return Case(
        name=f"Goland wing, multi-design basis of {n} vectors for the zone variables (beam FE, strip theory)",
        units="SI",
        b=B,
        V=140.0,
        Ms=phi.T @ M @ phi,
        Ks=phi.T @ K @ phi,
        Bs=np.zeros((n, n)),
        Mc=np.zeros((n, 0)),
        k=K_TABLE_HIGH.copy(),
        Qs=strip_gaf(beam(), phi, K_TABLE_HIGH, B, A),
        Qc=np.zeros((K_TABLE_HIGH.size, n, 0), complex),
        modes=[f"mode {i + 1}" for i in range(N_MODES)] + [f"basis {i + 1}" for i in range(N_MODES, n)],
        rfa={"method": "minimum-state", "auto": True},
        q_design=Q_DESIGN_ZONE,
        q_max=30000.0,
        density=1.225,
        design=zone_design(phi),
    )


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
    spath = save_case(goland_structure(), out / "goland_structure.yaml")
    print(f"wrote {spath} (the zone variables' basis; fitted per design cycle in its design modes)")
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
