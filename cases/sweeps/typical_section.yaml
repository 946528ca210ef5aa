# Flutter clearance of the ASE typical section over q_d and gain sets (omase sweep cases/sweeps/typical_section.yaml)
format: omase-sweep/1
cases: [../typical_section/ase.yaml, ../typical_section/ase2.yaml]
q_design: [20000.0, 30000.0, 40000.0, 50000.0]
gains:
  nominal: null
  half: {scale: 0.5}
  open loop: {scale: 0.0}
executor: {kind: process, workers: 2}
output: ../../reports/sweeps/typical_section.csv
plot: ../../reports/sweeps/typical_section.png
