format: omase-case/1
name: HP-1 typical section (2 DOF, open loop)
units: SI
reference: {semichord: 1.0, velocity: 200.0}
structure:
  npz: hp1.npz
  modes: [plunge, pitch]
aerodynamics:
  npz: hp1.npz
  rfa: {method: minimum-state, auto: true}
analysis: {q_max: 60000.0, density: 1.225}
