"""Vision: tip measurement from top-view camera frames (numpy + OpenCV, no ROS, no rig).

:func:`measure_tip` turns one mono8 frame into a :class:`TipResult` (tip angle,
position, confidence, or the reason the frame is unusable); it is a thin driver over
stages (:class:`Stages`: frame, march, end, refine, tangent, to-world, confidence), each
in its own module. :func:`open_source` reads frames from image files, folders, videos
and V4L2 devices (:mod:`amscr_ros.vision.sources`). Its benchmark on rendered frames lives in
:mod:`amscr_ros.bench.tracker`.
"""

from __future__ import annotations

from amscr_ros.vision.errors import SourceError, SourceLost, TrackerOptionsError, VisionError
from amscr_ros.vision.frame import CameraGeometry
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.result import Invalid, TipResult
from amscr_ros.vision.sources import FrameSource, SourceFrame, iter_sources, open_source
from amscr_ros.vision.tip import DEFAULT_STAGES, Stages, measure_tip
from amscr_ros.vision.tracker import Tracker

__all__ = [
    "DEFAULT_STAGES",
    "CameraGeometry",
    "FrameSource",
    "Invalid",
    "SourceError",
    "SourceFrame",
    "SourceLost",
    "Stages",
    "TipResult",
    "TrackerOptions",
    "Tracker",
    "TrackerOptionsError",
    "VisionError",
    "iter_sources",
    "measure_tip",
    "open_source",
]
