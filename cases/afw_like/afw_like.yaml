format: omase-case/1
name: AFW-like wing (beam FE, DLM Mach 0.9; not the AFW data)
units: in-lb-s
reference: {semichord: 10.5, velocity: 11000.0}
structure:
  npz: afw_like.npz
  modes: [roll, elastic 1, elastic 2, elastic 3, elastic 4, elastic 5]
  design: afw_like.design.npz
aerodynamics:
  npz: afw_like.npz
  rfa: {method: minimum-state, auto: true}
control:
  surfaces: [LE_in, TE_in, LE_out, TE_out]
  actuators:
  - {surface: LE_in, a: 376.99111843077515, omega: 251.32741228718345, zeta: 0.6}
  - {surface: TE_in, a: 376.99111843077515, omega: 251.32741228718345, zeta: 0.6}
  - {surface: LE_out, a: 376.99111843077515, omega: 251.32741228718345, zeta: 0.6}
  - {surface: TE_out, a: 376.99111843077515, omega: 251.32741228718345, zeta: 0.6}
  sensors:
  - name: roll_rate
    kind: rate
    modal: [0.09995444520923986, -0.21629289450744024, 0.034570918830726535, 0.33670701490028404,
      0.13785717208374437, -0.10978928675676143]
    location: {y: 0.0}
    modal_d:
      y: [-1.1340907966154942e-15, 4.175043291580502e-06, -3.610891442262768e-07,
        -5.84491293108478e-05, -1.7730166273666525e-05, 0.0001117037665936891]
  gains:
  - [0.0]
  - [-0.124]
  - [0.0]
  - [0.0]
analysis: {q_design: 1.5, q_max: 6.0}
