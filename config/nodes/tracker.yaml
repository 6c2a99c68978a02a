# Parameters of the tracker node (ros2 run amscr_ros tracker --ros-args --params-file <this>).
# The camera geometry must match the camera's (config/nodes/rig_sim.yaml on the simulated rig).
tracker:
  ros__parameters:
    # tracker options, changeable at run time (amscr_ros.vision.tip.TrackerOptions)
    expected_length_mm: 25.0  # free length of the robot, mm; 0 = no length check
    length_tolerance_mm: 2.0
    min_contrast: 0.25
    fit_window_mm: 3.0
    step_mm: 1.0
    # read-only (set at start only)
    use_camera_info: true     # size, focal length and distortion from /camera/camera_info
    compressed: false         # also measure /camera/image_raw/compressed
    width_px: 640
    height_px: 480
    px_per_mm: 10.0
    base_u_px: 320.0
    base_v_px: 300.0
    focal_px: 800.0
    robot_width_mm: 1.0
    clamp_length_mm: 5.0
    clamp_block_width_mm: 6.0
    clamp_block_length_mm: 8.0
    background_grey: 220
    robot_grey: 30
    clamp_grey: 110
