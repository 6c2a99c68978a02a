name: lab_camera
description: The ideal rig seen by a lab's camera - rolled 2 deg against the clamp, a rod cut flat by hand, the jig on graph paper over a light panel, a little sensor noise. Only the camera changes; calibrate it (amscr camera-calibrate) from a zero-field frame before tracking.
seed: 11
effects:
  camera:
    camera_pose: {roll_deg: 2.0}
    rod: {end: flat}
    background: {kind: graph_paper, pitch_mm: 1.0, angle_deg: 3.0, offset_x_mm: 0.4}
    lighting: {mode: back, level: 220.0}
    sensor_noise: {sigma: 2.0}
