format: omase-case/1
name: ASE typical section, pitch-rate loop through a second-order roll-off
units: SI
reference: {semichord: 1.0, velocity: 300.0}
structure:
  npz: ase_filtered.npz
  modes: [plunge, pitch]
aerodynamics:
  npz: ase_filtered.npz
  rfa: {method: minimum-state, auto: true}
control:
  surfaces: [flap]
  actuators:
  - {surface: flap, a: 300.0, omega: 400.0, zeta: 0.7}
  sensors:
  - name: pitch_rate
    kind: rate
    modal: [0.0, 1.0]
  gains:
  - [0.03]
  law:
  - actuator: flap
    sensor: pitch_rate
    blocks:
    - lowpass2: {omega: 600.0, zeta: 0.7}
analysis: {q_design: 40000.0, q_max: 150000.0}
