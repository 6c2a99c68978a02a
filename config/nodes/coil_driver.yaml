# Parameters of the coil_driver node (ros2 run amscr_ros coil_driver --ros-args --params-file <this>).
# Floats are written with a decimal point (ROS parameters are typed; an int is accepted for a
# float too). Ranges as the node declares them (docs/parameters.md); anything else is refused
# at start with one line naming the parameter.
coil_driver:
  ros__parameters:
    rate_hz: 200.0            # driver step and publish rate of /coils/currents and /field/applied, in [1, 2000] Hz
    ramp_tau_s: 0.05          # first-order ramp of the commanded currents, in [0, 60] s (0 = immediate); rig.yaml's default
    command_timeout_s: 0.5    # watchdog: no /field/request for this long ramps to 0 A, in (0, inf] s (.inf: none); rig.yaml's default
    # read-only (set at start only)
    current_limit_a: 20.0     # per-coil limit, in (0, 20] A: at most rig.yaml's current_limit_a
    backend: simulated        # coil hardware backend (amscr_ros.rig.backends.BACKENDS)
    scene: ideal              # scene of the simulated rig: a name in config/scenes or a YAML path
    rig_config: ""            # rig calibration and limits; "" = the package's config/rig.yaml
    auto_enable: true         # enable at start (simulated rig); false on real hardware: call ~/enable
