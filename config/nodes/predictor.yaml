# Parameters of the predictor node (ros2 run amscr_ros predictor --ros-args --params-file <this>).
# Floats are written with a decimal point: ROS parameters are typed. Ranges as the node
# declares them (docs/parameters.md).
predictor:
  ros__parameters:
    publish_margin: false              # stability margin in each Posture (one eigen-solve per field); may change at run time
    # read-only (set at start only)
    robot: conventional                # a name in config/robots or a YAML path
    # table_magnitude_a_per_m: 30000.0 # branch table magnitude, in (0, 1e+06] A/m; default: the robot's working field.
    #                                  # Other magnitudes are followed by live continuation (slower)
    field_topic: field/applied         # one of field/applied, field/request (FieldState: what the coils make; FieldRequest)
