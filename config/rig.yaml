# Calibration and limits of the 3-axis Helmholtz-coil rig (SI units).
# Read by amscr_ros.rig.coils.load_rig_config; every key is optional (defaults shown).

# Rows of the coil constant matrix K in (A/m)/A: H = K I. Column j is the field per
# ampere in coil j; off-diagonal terms are cross-coupling. 20 A -> 50 kA/m per axis.
coil_constant_matrix:
  - [2500.0, 0.0, 0.0]
  - [0.0, 2500.0, 0.0]
  - [0.0, 0.0, 2500.0]

current_limit_a: 20.0             # per coil, A; requests beyond are scaled down as a vector
working_field_a_per_m: 30000.0    # experiments' field, A/m (12 A per axis at most)
max_field_a_per_m: 50000.0        # largest accepted request, A/m
ramp_tau_s: 0.05                  # first-order ramp of the commanded currents, s (0 = immediate)
command_timeout_s: 0.5            # watchdog: no request for this long -> the safe ramp to 0 A, s (.inf: off)
safe_ramp_s: 0.1                  # the safe ramp (watchdog, disable, clean stop): a line to exactly 0 A, s, <= 0.2
overcurrent_margin_a: 0.2         # trip when a measured current exceeds current_limit_a + this, A (sensor noise)
tracking_tolerance_a: 0.5         # trip when a settled coil's measured current is off the commanded one by more than
tracking_tolerance_rel: 0.05      #   this + this x |commanded| (0.5 A + 5 %: a supply off or at its voltage limit), A, >= margin
tracking_settle_s: 0.1            # ... once its command moved slower than tolerance / this for this long, s (ramp, L/R lag)
coil_resistance_ohm: 2.0          # DC resistance of one coil pair with leads, ohm (scpi compliance = this x current_limit_a)
temperature_limit_c: 70.0         # driver faults above this coil temperature, degC
power_limit_w: 1500.0             # driver faults above this total coil power (sum R I^2), W
