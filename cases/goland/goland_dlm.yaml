format: omase-case/1
name: Goland wing (beam FE, doublet lattice 8 x 24 panels, Mach 0)
units: SI
reference: {semichord: 0.9144, velocity: 170.0}
structure:
  npz: goland_dlm.npz
  modes: [mode 1, mode 2, mode 3, mode 4, mode 5, mode 6]
  design: goland_dlm.design.npz
aerodynamics:
  npz: goland_dlm.npz
  rfa: {method: minimum-state, auto: true}
analysis:
  q_max: 30000.0
  density: 1.02
  densities: [1.225]
