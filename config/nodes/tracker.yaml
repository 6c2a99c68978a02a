# Parameters of the tracker node (ros2 run amscr_ros tracker --ros-args --params-file <this>).
# The camera geometry must match the camera's (config/nodes/rig_sim.yaml on the simulated rig).
# Ranges as the node declares them (docs/parameters.md): the options' are
# amscr_ros.vision.options.TrackerOptions', the camera's amscr_ros.rig.camera.CameraSpec's.
tracker:
  ros__parameters:
    # tracker options, changeable at run time (the others keep TrackerOptions' defaults:
    # refine_spacing_mm, chord_mm, max_width_ratio, max_turn_deg, tip_cap)
    expected_length_mm: 25.0  # free length of the robot, in [0, 1000] mm; 0 = no length check
    length_tolerance_mm: 2.0  # in (0, 1000] mm
    min_contrast: 0.25        # in (0, 0.999]
    fit_window_mm: 3.0        # in [0.5, 20] mm
    step_mm: 1.0              # in [0.1, 5] mm
    # read-only (set at start only)
    # camera calibration of amscr camera-calibrate (a YAML path); "" = none: the camera is
    # the geometry below, with camera_info's size, focal length and distortion. A
    # calibration wins over both (and gives expected_length_mm, unless that is 0).
    calibration_file: ""
    use_camera_info: true     # size, focal length and distortion from /camera/camera_info
    compressed: false         # also measure /camera/image_raw/compressed
    width_px: 640             # in [16, 10000] px
    height_px: 480            # in [16, 10000] px
    px_per_mm: 10.0           # in [0.001, 1000] px/mm
    base_u_px: 320.0          # in [0, 10000] px (and inside the image)
    base_v_px: 300.0          # in [0, 10000] px (and inside the image)
    focal_px: 800.0           # in [0.001, 1e+06] px
    robot_width_mm: 1.0       # in [0.001, 10] mm
    clamp_length_mm: 5.0      # in [0, 100] mm (and within the block)
    clamp_block_width_mm: 6.0 # in [0.001, 100] mm (and wider than the robot)
    clamp_block_length_mm: 8.0 # in [0.001, 100] mm
    background_grey: 220      # in [0, 255]
    robot_grey: 30            # in [0, 255], at least 32 levels from the background
    clamp_grey: 110           # in [0, 255]
