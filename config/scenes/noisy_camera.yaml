name: noisy_camera
description: A real camera on an ideal rig - sensor noise, slight defocus, uneven backlight, mild barrel distortion (with the matching CameraInfo), 2 % dropped frames.
seed: 21
effects:
  camera:
    sensor_noise: {sigma: 3.0}                      # grey levels rms
    defocus_blur: {radius_px: 1.0}
    uneven_lighting: {gradient: 0.2, gradient_angle_deg: 30.0, vignette: 0.2}
    lens_distortion: {k1: -0.05, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0}
    dropped_frames: {probability: 0.02}
