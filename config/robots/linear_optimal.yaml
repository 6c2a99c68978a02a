name: linear_optimal
description: >
  The conventional robot's sample with the linear magnetization pattern at its optimal
  tip angle psi_tip = 102.4 deg, which maximizes |theta_max-| (133.93 deg against the
  conventional 123 deg at n = 10). Reproduce with `amscr design --pattern linear`
  (optimum on the 0.1 deg grid 0..180 deg; plateau within 0.1 deg: 93.4..111.2 deg);
  test/model checks it.
pattern: {name: linear, tip_deg: 102.4}
n: 10
discretization: paper
params:
  youngs_modulus_pa: 3.0e+6
  width_mm: 3.0
  thickness_mm: 1.0
  free_length_mm: 25.0
  clamped_length_mm: 5.0
  magnetization_a_per_m: 45479.64768
  field_a_per_m: 30000.0
