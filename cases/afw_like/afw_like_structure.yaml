format: omase-case/1
name: AFW-like wing, multi-design basis of 20 vectors (beam FE, DLM Mach 0.9; not
  the AFW data)
units: in-lb-s
reference: {semichord: 10.5, velocity: 11000.0}
structure:
  npz: afw_like_structure.npz
  modes: [roll, elastic 1, elastic 2, elastic 3, elastic 4, elastic 5, basis 6, basis
      7, basis 8, basis 9, basis 10, basis 11, basis 12, basis 13, basis 14, basis
      15, basis 16, basis 17, basis 18, basis 19]
  design: afw_like_structure.design.npz
aerodynamics:
  npz: afw_like_structure.npz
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
    modal: [0.09995444520995625, -0.21629289450709807, 0.03457091882760423, 0.33670701489891747,
      0.1378571720841334, -0.10978928675604391, -0.49337392878180625, -0.04108152770450668,
      -0.2898116654764193, 0.4269151558757151, 0.42152418672397063, -0.3424768054067419,
      -0.5661105588852071, -0.42723840252293294, -0.1432474187695428, 0.6052446956318375,
      0.2681621049839377, 0.07875794664770208, -0.6490837766024925, -0.9257695752343819]
    location: {y: 0.0}
    modal_d:
      y: [-9.992007221626409e-16, 4.175043305076898e-06, -3.6108914397425806e-07,
        -5.8449129313742354e-05, -1.7730166278817627e-05, 0.00011170376660191161,
        0.0003617578462400406, -0.00014373472478056148, 0.000615711121380258, -0.0002532400528462153,
        -0.001114693160253366, -1.9265029298942693e-05, 0.0020060045445784436, 0.0012042221078071291,
        0.0012103956976862729, -0.0035533190604435383, -0.0009372340983597738, -0.000707594632979841,
        0.004433643963187572, 0.00812830136727083]
  gains:
  - [0.0]
  - [-0.124]
  - [0.0]
  - [0.0]
analysis: {q_design: 1.5, q_max: 6.0}
