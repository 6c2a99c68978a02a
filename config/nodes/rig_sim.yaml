# Parameters of the rig_sim node (ros2 run amscr_ros rig_sim --ros-args --params-file <this>).
# The camera geometry must match the tracker's (config/nodes/tracker.yaml). Ranges as the
# node declares them (docs/parameters.md; the camera's are amscr_ros.rig.camera.CameraSpec's).
rig_sim:
  ros__parameters:
    fps: 30.0                 # camera frame rate, in [0.1, 1000] 1/s
    plant_rate_hz: 100.0      # robot updates and /rig/true_posture, in [1, 2000] Hz
    # read-only (set at start only)
    robot: conventional       # a name in config/robots or a YAML path
    scene: ideal              # a name in config/scenes or a YAML path
    rig_config: ""            # model K for the true field when the scene has no calibration_mismatch; "" = config/rig.yaml
    driver_timeout_s: 0.5     # the supplies' watchdog: no coils/currents for this long = the driver gone, field 0, in [0.01, 10] s
    publish_clock: false      # true: publish /clock and run on the simulated rig's own time (use_sim_time for the others)
    time_scale: 1.0           # simulated seconds per wall second, in [0.01, 100] (with publish_clock; > 1: faster than real time)
    clock_rate_hz: 250.0      # /clock messages per wall second, in [1, 2000] Hz (with publish_clock)
    width_px: 640             # in [16, 10000] px
    height_px: 480            # in [16, 10000] px
    px_per_mm: 10.0           # in [0.001, 1000] px/mm
    base_u_px: 320.0          # clamp exit, in [0, 10000] px (and inside the image)
    base_v_px: 300.0          # in [0, 10000] px (and inside the image)
    focal_px: 800.0           # in [0.001, 1e+06] px
    robot_width_mm: 1.0       # the conventional robot's in-plane thickness (default: from the robot file), in [0.001, 10] mm
    clamp_length_mm: 5.0      # in [0, 100] mm (and within the block)
    clamp_block_width_mm: 6.0 # in [0.001, 100] mm (and wider than the robot)
    clamp_block_length_mm: 8.0 # in [0.001, 100] mm
    background_grey: 220      # in [0, 255]
    robot_grey: 30            # in [0, 255], at least 32 levels from the background
    clamp_grey: 110           # in [0, 255]
