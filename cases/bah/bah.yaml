format: omase-case/1
name: bah_plane_qhh (NASTRAN SOL 145, Mach 0.2; Q(0) from the real part at k = 0.001)
units: SI
reference: {semichord: 2.0, velocity: 450.0}
structure:
  npz: bah.npz
  modes: [mode 1 (0 Hz), mode 2 (0 Hz), mode 3 (2.454 Hz), mode 4 (3.754 Hz), mode
      5 (8.703 Hz), mode 6 (9.002 Hz), mode 7 (14.51 Hz), mode 8 (22.16 Hz), mode
      9 (41.23 Hz), mode 10 (56.56 Hz)]
aerodynamics:
  npz: bah.npz
  rfa: {method: minimum-state, auto: true}
analysis: {q_max: 279070.3125, density: 1.225}
