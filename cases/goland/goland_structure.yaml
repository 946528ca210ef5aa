format: omase-case/1
name: Goland wing, multi-design basis of 20 vectors for the zone variables (beam FE,
  strip theory)
units: SI
reference: {semichord: 0.9144, velocity: 140.0}
structure:
  npz: goland_structure.npz
  modes: [mode 1, mode 2, mode 3, mode 4, mode 5, mode 6, basis 7, basis 8, basis
      9, basis 10, basis 11, basis 12, basis 13, basis 14, basis 15, basis 16, basis
      17, basis 18, basis 19, basis 20]
  design: goland_structure.design.npz
aerodynamics:
  npz: goland_structure.npz
  rfa: {method: minimum-state, auto: true}
analysis: {q_design: 9000.0, q_max: 30000.0, density: 1.225}
