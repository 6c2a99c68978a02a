# Parameters of the sweep node (ros2 run amscr_ros sweep --ros-args --params-file <this>).
# All read-only: a sweep is configured once, runs, and exits. Floats with a decimal point.
# Ranges as the node declares them (docs/parameters.md).
sweep:
  ros__parameters:
    experiment: reference_sweep        # a name in config/experiments or a YAML path (required)
    rate_hz: 100.0                     # field/request rate along the plan, in [1, 1000] Hz
    record: true                       # call recorder/start before and recorder/stop after
    require_active_driver: true        # refuse to start unless coil_driver/get_state says active
    driver_timeout_s: 0.5              # abort when coils/currents are silent this long, in [0, 60] s (0 = do not watch)
    start_delay_s: 1.0                 # wait before connecting, in [0, 600] s
    service_timeout_s: 30.0            # wait this long for the graph (driver, recorder) and each service, in [0, 600] s
    stop_delay_s: 0.5                  # hold after the end so the last messages reach the recorder, in [0, 60] s
