"""Vision: tip measurement from top-view camera frames (numpy + OpenCV, no ROS, no rig).

:func:`measure_tip` turns one mono8 frame into a :class:`TipResult` (tip angle,
position, confidence, or the reason the frame is unusable); :func:`bench_tracker` times
it on synthetic frames.
"""
from __future__ import annotations

from amscr_ros.vision.bench import bench_tracker
from amscr_ros.vision.errors import TrackerOptionsError, VisionError
from amscr_ros.vision.tip import CameraGeometry, TipResult, TrackerOptions, measure_tip

__all__ = [
    "CameraGeometry",
    "TipResult",
    "TrackerOptions",
    "TrackerOptionsError",
    "VisionError",
    "bench_tracker",
    "measure_tip",
]
