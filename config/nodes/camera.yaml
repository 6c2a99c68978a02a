# Parameters of the camera node (ros2 run amscr_ros camera --ros-args --params-file <this>):
# the lab's camera (a V4L2 device, a video file or a folder of images) on camera/image_raw
# and camera/camera_info. On the simulated rig rig_sim is the camera; do not run both.
# Ranges as the node declares them (docs/parameters.md).
camera:
  ros__parameters:
    # may change at run time
    rate_hz: 0.0              # frames per second, in [0, 1000] Hz; 0 = the source's own (10 Hz for images and folders)
    # read-only (set at start only)
    source: /dev/video0       # a device (/dev/videoN or its index N), a video file, an image or a folder of images
    loop: false               # start a file again at its end; false: stop publishing at the end (the node exits 0)
    frame_id: camera          # frame id of the Image and CameraInfo headers
    calibration_file: ""      # amscr camera-calibrate's YAML: CameraInfo's size, K and D; "" = K from focal_px, D zero
    focal_px: 800.0           # K's focal length without a calibration, in (0, 1e+06] px
    encoding: mono8           # one of mono8, bgr8 (colour frames are converted with OpenCV)
    reconnect_s: 1.0          # a device that stopped delivering frames is reopened this often, in [0.05, 60] s
