# Parameters of the coil_driver node (ros2 run amscr_ros coil_driver --ros-args --params-file <this>).
# Floats are written with a decimal point (ROS parameters are typed; an int is accepted for a
# float too). Ranges as the node declares them (docs/parameters.md); anything else is refused
# at start with one line naming the parameter.
# The driver is a managed node and starts unconfigured at 0 A: configure, then activate
# (coil_driver/change_state) to drive the coils; nothing in this file switches them on.
coil_driver:
  ros__parameters:
    rate_hz: 200.0            # step and publish rate between requests (a request publishes at once), in [1, 2000] Hz
    ramp_tau_s: 0.05          # first-order ramp of the commanded currents, in [0, 60] s (0 = immediate); rig.yaml's default
    command_timeout_s: 0.5    # watchdog: no field/request for this long takes the safe ramp to 0 A, in (0, inf] s (.inf: none); rig.yaml's default
    # read-only (set at start only)
    current_limit_a: 20.0     # per-coil limit, in (0, 20] A: at most rig.yaml's current_limit_a
    rig_config: ""            # rig calibration and limits; "" = the package's config/rig.yaml
    backend: simulated        # one of scpi, simulated (amscr_ros.rig.backends.BACKENDS; docs/hardware.md)
    scene: ideal              # simulated backend: a name in config/scenes or a YAML path
    # scpi backend: programmable supplies over PyVISA (ignored by the simulated backend)
    visa_library: ""          # @py, @ivi or FILE@sim; "" = the simulated supplies of config/instruments/bench_supply.yaml
    visa_resources: ["TCPIP0::coil-supply.sim::inst0::INSTR"]   # one three-channel supply, or three (x, y, z)
    visa_timeout_s: 0.5       # time-out of every read, in [0.01, 10] s
    supply_dialect: inst_nsel # one of inst_nsel, inst_nsel_no_watchdog (amscr_ros.rig.backends.DIALECTS)
    supply_compliance_v: 0.0  # voltage compliance of every output, in [0, 1000] V: 0 = R x I_max (rig.yaml coil_resistance_ohm x current_limit_a), else >= 0.1
    supply_watchdog_s: 0.5    # the supplies' output watchdog (off without SCPI traffic), in [0, 60] s (0 = not armed)
    supply_poll_period_s: 0.02    # read-back of the currents and error queues, in [0.001, 1] s (below half the watchdog)
    supply_update_period_s: 0.005 # shortest time between setpoint writes, in [0, 1] s (0 A goes at once)
