"""Vision: tip measurement from top-view camera frames (numpy + OpenCV, no ROS, no rig).

:func:`measure_tip` turns one mono8 frame into a :class:`TipResult` (tip angle,
position, confidence, or the reason the frame is unusable). Its benchmark on rendered
frames lives with the benchmarks, in :mod:`amscr_ros.bench.tracker`.
"""

from __future__ import annotations

from amscr_ros.vision.errors import TrackerOptionsError, VisionError
from amscr_ros.vision.tip import CameraGeometry, TipResult, TrackerOptions, measure_tip

__all__ = [
    "CameraGeometry",
    "TipResult",
    "TrackerOptions",
    "TrackerOptionsError",
    "VisionError",
    "measure_tip",
]
