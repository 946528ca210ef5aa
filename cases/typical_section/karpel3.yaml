format: omase-case/1
name: Karpel 3-DOF typical section (flap on a hinge spring)
units: SI
reference: {semichord: 1.0, velocity: 300.0}
structure:
  npz: karpel3.npz
  modes: [plunge, pitch, flap]
aerodynamics:
  npz: karpel3.npz
  rfa: {method: minimum-state, auto: true}
analysis: {q_max: 100000.0, density: 1.225}
