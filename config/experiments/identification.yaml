name: identification
description: >
  A sweep designed for `amscr fit` (docs/fit.md, "Which runs identify what"): the full
  loop 0 -> +300 -> -300 -> 0 deg at 20, 30 and 40 kA/m, 45 deg/s, with zero field before
  and after. Both directions and +-300 deg pass both folds on each side at every
  magnitude for the shipped robots (the conventional robot snaps near +-(120..240) deg,
  the linear-pattern one near -100..-200 and +160..+280 deg); zero field shows the
  camera offset on the straight rod; three magnitudes make Lambda change the posture in
  a way the offsets, psi_tip and n cannot mimic. 40 kA/m needs 16 A per coil (limit 20 A).
  About 85 s.
repeats: 1
steps:
  - {name: zero field, set: {magnitude_a_per_m: 0, direction_deg: 0}, dwell_s: 1.0}
  - {name: 20 kA/m on, set: {magnitude_a_per_m: 20000}, dwell_s: 0.5}
  - {name: 20 kA/m up, ramp: {direction_deg: 300}, rate_deg_per_s: 45}
  - {name: 20 kA/m down, ramp: {direction_deg: -300}, rate_deg_per_s: 45}
  - {name: 20 kA/m back, ramp: {direction_deg: 0}, rate_deg_per_s: 45}
  - {name: 30 kA/m on, set: {magnitude_a_per_m: 30000}, dwell_s: 0.5}
  - {name: 30 kA/m up, ramp: {direction_deg: 300}, rate_deg_per_s: 45}
  - {name: 30 kA/m down, ramp: {direction_deg: -300}, rate_deg_per_s: 45}
  - {name: 30 kA/m back, ramp: {direction_deg: 0}, rate_deg_per_s: 45}
  - {name: 40 kA/m on, set: {magnitude_a_per_m: 40000}, dwell_s: 0.5}
  - {name: 40 kA/m up, ramp: {direction_deg: 300}, rate_deg_per_s: 45}
  - {name: 40 kA/m down, ramp: {direction_deg: -300}, rate_deg_per_s: 45}
  - {name: 40 kA/m back, ramp: {direction_deg: 0}, rate_deg_per_s: 45}
  - {name: field off, set: {magnitude_a_per_m: 0}, dwell_s: 1.0}
