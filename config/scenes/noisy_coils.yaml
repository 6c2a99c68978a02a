name: noisy_coils
description: Realistic coil electronics (L/R response on a 48 V supply, sensor noise, 16-bit DAC, heating, 5 ms latency); ideal robot and camera.
seed: 11
effects:
  coils:
    # Helmholtz pair of about 30 mH and 2 ohm (tau = L/R = 15 ms) on a 48 V amplifier
    # whose current loop (20 V/A) brings tau down to about 1.4 ms until the voltage limit.
    coil_response: {inductance_h: 0.03, resistance_ohm: 2.0, supply_voltage_v: 48.0, controller_gain_ohm: 20.0}
    current_noise: {sigma_a: 0.005}             # 5 mA rms current-sensor noise
    dac_quantization: {bits: 16, full_scale_a: 20.0}   # LSB = 0.61 mA
    # A few kg of copper per pair (3000 J/K), fan-cooled (0.1 K/W): tau = 300 s; at the
    # working field (288 W) it settles near 54 degC, below the 80 degC trip.
    thermal: {resistance_ohm: 2.0, heat_capacity_j_per_k: 3000.0, thermal_resistance_k_per_w: 0.1, ambient_c: 25.0, trip_c: 80.0}
    command_latency: {delay_s: 0.005}
