name: identification_short
description: >
  The identification sweep shortened for tests and quick checks (docs/fit.md): the loop
  0 -> +280 -> -280 -> 0 deg at 20 and 40 kA/m, 120 deg/s, with zero field before and
  after; both folds on each side at both magnitudes for the shipped robots. About 21 s.
repeats: 1
steps:
  - {name: zero field, set: {magnitude_a_per_m: 0, direction_deg: 0}, dwell_s: 0.5}
  - {name: 20 kA/m on, set: {magnitude_a_per_m: 20000}, dwell_s: 0.3}
  - {name: 20 kA/m up, ramp: {direction_deg: 280}, rate_deg_per_s: 120}
  - {name: 20 kA/m down, ramp: {direction_deg: -280}, rate_deg_per_s: 120}
  - {name: 20 kA/m back, ramp: {direction_deg: 0}, rate_deg_per_s: 120}
  - {name: 40 kA/m on, set: {magnitude_a_per_m: 40000}, dwell_s: 0.3}
  - {name: 40 kA/m up, ramp: {direction_deg: 280}, rate_deg_per_s: 120}
  - {name: 40 kA/m down, ramp: {direction_deg: -280}, rate_deg_per_s: 120}
  - {name: 40 kA/m back, ramp: {direction_deg: 0}, rate_deg_per_s: 120}
  - {name: field off, set: {magnitude_a_per_m: 0}, dwell_s: 0.5}
