name: reference_sweep
description: >
  The sweep of the reference study: 30 kA/m, field direction 0 -> +360 -> -360 -> 0 deg
  (the hysteresis loop with both snaps on each side).
repeats: 1
steps:
  - {name: field on, set: {magnitude_a_per_m: 30000, direction_deg: 0}, dwell_s: 1.0}
  - {name: sweep up, ramp: {direction_deg: 360}, rate_deg_per_s: 30}
  - {name: sweep down, ramp: {direction_deg: -360}, rate_deg_per_s: 30}
  - {name: back to zero, ramp: {direction_deg: 0}, rate_deg_per_s: 30}
  - {name: field off, set: {magnitude_a_per_m: 0}, dwell_s: 0.5}
