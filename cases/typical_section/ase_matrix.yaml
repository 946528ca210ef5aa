format: omase-case/1
name: ASE typical section, split flap, one compensator for both halves (law as matrices)
units: SI
reference: {semichord: 1.0, velocity: 300.0}
structure:
  npz: ase_matrix.npz
  modes: [plunge, pitch]
aerodynamics:
  npz: ase_matrix.npz
  rfa: {method: minimum-state, auto: true}
control:
  surfaces: [flap_in, flap_out]
  actuators:
  - {surface: flap_in, a: 300.0, omega: 400.0, zeta: 0.7}
  - {surface: flap_out, a: 200.0, omega: 300.0, zeta: 0.6}
  sensors:
  - name: pitch_rate
    kind: rate
    modal: [0.0, 1.0]
  gains:
  - [1.0]
  - [1.0]
  law: {npz: ase_matrix.law.npz}
analysis: {q_design: 40000.0, q_max: 150000.0}
