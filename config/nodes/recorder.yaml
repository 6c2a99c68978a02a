# Parameters of the recorder node (ros2 run amscr_ros recorder --ros-args --params-file <this>).
# Floats are written with a decimal point: ROS parameters are typed. Ranges as the node
# declares them (docs/parameters.md).
recorder:
  ros__parameters:
    # may change at run time; apply to the next bag (flush_period_s at once)
    output_dir: bags/                  # folder of the bags, relative to the working directory
    bag_name: ""                       # "" = amscr_<YYYYmmdd_HHMMSS>; a name in use gets _2, _3, ...
    compression: zstd                  # one of none, zstd (MCAP chunk compression; frames shrink ~50x)
    flush_period_s: 1.0                # the open chunk goes to disk (fsynced) this often: what a crash can lose, in [0.01, 3600] s
    # read-only (set at start only)
    autostart: true                    # open a bag at start; false: ~/start and ~/stop (the sweep calls them)
    topics:                            # names from amscr_ros.bags.topics (QoS from there too)
      - field/request
      - field/applied
      - coils/currents
      - rig/true_posture
      - camera/image_raw
      - camera/camera_info
      - tracker/tip
      - predictor/posture
      - predictor/marker
      - experiment/events
      - diagnostics
