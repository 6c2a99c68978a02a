name: short_sweep
description: >
  A short sweep for tests and quick checks: 30 kA/m, 0 -> +240 -> -240 -> 0 deg at
  60 deg/s; crosses both folds of each side (four snaps for the conventional robot).
repeats: 1
steps:
  - {name: field on, set: {magnitude_a_per_m: 30000, direction_deg: 0}, dwell_s: 0.5}
  - {name: sweep up, ramp: {direction_deg: 240}, rate_deg_per_s: 60}
  - {name: sweep down, ramp: {direction_deg: -240}, rate_deg_per_s: 60}
  - {name: back to zero, ramp: {direction_deg: 0}, rate_deg_per_s: 60}
  - {name: field off, set: {magnitude_a_per_m: 0}, dwell_s: 0.3}
