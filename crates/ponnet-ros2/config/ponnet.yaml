# ROS 2 parameters of the ponnet-ros2 node: each is a flag of `ponnet-ros2 --help`, with `_`
# for `-` (`--camera-height` is camera_height). Used as
#   ponnet-ros2 --ros-args --params-file crates/ponnet-ros2/config/ponnet.yaml
# or by launch/ponnet.launch.py. `-p name:=value` after it overrides a value; the DDS domain
# comes from ROS_DOMAIN_ID (or domain_id here).
ponnet:
  ros__parameters:
    # Trained (or calibrated) checkpoint: `ponnet train`, `ponnet calibrate`.
    checkpoint: run/calibrated.safetensors
    # What is placed where; without these three the node waits for a
    # ponnet_msgs/PlacingRequest on <output_prefix>/request.
    roi: [240, 200, 160, 160]          # x, y, w, h in RGB pixels
    target: [0.07, 0.12, 0.07]         # w, h, l in metres
    camera_height: 1.1                 # metres above the floor
    # A RealSense-style driver's topics.
    rgb_topic: /camera/color/image_raw
    depth_topic: /camera/aligned_depth_to_color/image_raw
    camera_info_topic: /camera/color/camera_info
    output_prefix: /ponnet
    sync_tolerance_ms: 20.0
    overlays: false
    qos: sensor-data                   # or reliable
    network: all                       # or loopback
