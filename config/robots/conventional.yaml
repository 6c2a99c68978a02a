name: conventional
description: >
  Uniformly magnetized robot of the reference study (CMSCR): PDMS + 20 vol% NdFeB,
  30 mm sample, 25 mm free, 3 mm x 1 mm, E = 3 MPa, at 30 kA/m. M is calibrated so that
  the paper discretization with n = 10 reaches theta_max = 123 deg
  (`amscr calibrate --target-deg 123`).
pattern: {name: uniform}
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
