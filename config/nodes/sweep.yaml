# Parameters of the sweep node (ros2 run amscr_ros sweep --ros-args --params-file <this>).
# All read-only: a sweep is configured once, runs, and exits. Floats with a decimal point.
sweep:
  ros__parameters:
    experiment: reference_sweep        # a name in config/experiments or a YAML path (required)
    rate_hz: 100.0                     # /field/request rate along the plan, Hz
    record: true                       # call /recorder/start before and /recorder/stop after
    enable_driver: true                # call /coil_driver/enable at start
    start_delay_s: 1.0                 # let the graph connect before starting, s
    service_timeout_s: 5.0             # wait this long for each service; absent: a warning, and on
    stop_delay_s: 0.5                  # hold after the end so the last messages reach the recorder, s
