# Parameters of the predictor node (ros2 run amscr_ros predictor --ros-args --params-file <this>).
# Floats are written with a decimal point: ROS parameters are typed.
predictor:
  ros__parameters:
    publish_margin: false              # stability margin in each Posture (one eigen-solve per field); may change at run time
    # read-only (set at start only)
    robot: conventional                # a name in config/robots or a YAML path
    # table_magnitude_a_per_m: 30000.0 # branch table magnitude, A/m; default: the robot's working field. Other
    #                                  # magnitudes are followed by live continuation (slower)
    field_topic: /field/applied        # /field/applied (FieldState, what the coils make) or /field/request (FieldRequest)
