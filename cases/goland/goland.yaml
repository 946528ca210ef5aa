format: omase-case/1
name: Goland wing (beam FE, strip theory)
units: SI
reference: {semichord: 0.9144, velocity: 140.0}
structure:
  npz: goland.npz
  modes: [mode 1, mode 2, mode 3, mode 4, mode 5, mode 6]
  design: goland.design.npz
aerodynamics:
  npz: goland.npz
  rfa: {method: minimum-state, auto: true}
analysis:
  q_max: 30000.0
  density: 1.225
  densities: [1.02]
