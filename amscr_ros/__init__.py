"""amscr_ros: energy model, simulated rig and ROS 2 nodes for magnetic soft continuum robots.

The physics (``amscr_ros.model``), the rig simulation (``amscr_ros.rig``), the vision
(``amscr_ros.vision``) and the bag tools (``amscr_ros.bags``) import numpy, scipy, OpenCV,
mcap and rosbags only; ``amscr_ros.nodes`` holds the rclpy adapters on top.
"""

from __future__ import annotations

__version__ = "0.1.0"
