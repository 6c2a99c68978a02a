# Parameters of the rig_sim node (ros2 run amscr_ros rig_sim --ros-args --params-file <this>).
# The camera geometry must match the tracker's (config/nodes/tracker.yaml).
rig_sim:
  ros__parameters:
    fps: 30.0                 # camera frame rate, 1/s
    plant_rate_hz: 100.0      # robot updates and /rig/true_posture, Hz
    # read-only (set at start only)
    robot: conventional       # a name in config/robots or a YAML path
    scene: ideal              # a name in config/scenes or a YAML path
    rig_config: ""            # model K for the true field when the scene has no calibration_mismatch; "" = config/rig.yaml
    width_px: 640
    height_px: 480
    px_per_mm: 10.0
    base_u_px: 320.0          # clamp exit, px
    base_v_px: 300.0
    focal_px: 800.0
    robot_width_mm: 1.0       # the conventional robot's in-plane thickness (default: from the robot file)
    clamp_length_mm: 5.0
    clamp_block_width_mm: 6.0
    clamp_block_length_mm: 8.0
    background_grey: 220
    robot_grey: 30
    clamp_grey: 110
