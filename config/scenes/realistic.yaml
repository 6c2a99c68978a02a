name: realistic
description: Everything a lab rig adds at once - coil electronics and a 1 % miscalibrated K, a finer true rod with fabrication spread of psi and relaxation dynamics, and a real camera. The predictor (n = 10, ideal K) is then honestly off.
seed: 31
effects:
  coils:
    coil_response: {inductance_h: 0.03, resistance_ohm: 2.0, supply_voltage_v: 48.0, controller_gain_ohm: 20.0}
    current_noise: {sigma_a: 0.005}
    dac_quantization: {bits: 16, full_scale_a: 20.0}
    command_latency: {delay_s: 0.005}
    calibration_mismatch: {gain_error: [0.01, -0.01, 0.0], cross_coupling: [[0.0, 0.005, 0.0], [0.005, 0.0, 0.0], [0.0, 0.0, 0.0]], rotation_z_rad: 0.0}
  robot:
    true_discretization: {n_true: 40, discretization: trapezoid}
    psi_spread: {sigma_deg: 2.0}
    relaxation: {tau_s: 0.05}
  camera:
    sensor_noise: {sigma: 3.0}
    defocus_blur: {radius_px: 1.0}
    uneven_lighting: {gradient: 0.2, gradient_angle_deg: 30.0, vignette: 0.2}
    dropped_frames: {probability: 0.02}
