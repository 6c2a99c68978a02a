"""Stage 5 of the tracker: from the image to the rig frame (mm, model.md angles).

The refined centreline and a point one pixel ahead of the tip, along its tangent, go
through the camera's :class:`~amscr_ros.vision.geometry.RigView` (undistorted, then
through the plane's homography: roll, scale, tilt); the tip angle is the direction of
that step in the rig, unwrapped near the image angle minus the clamp's image direction
(a robot curled past 180 deg keeps its turn count).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.frame import Frame
from amscr_ros.vision.march import wrap
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.refine import Centreline
from amscr_ros.vision.tangent import Tangent

__all__ = ["World", "to_world"]


@dataclass(frozen=True)
class World:
    """The measurement in the world frame (:func:`to_world`).

    Parameters
    ----------
    centreline_mm : ndarray, shape (k, 2)
        (x, y) mm from the clamp exit to the tip.
    tip_angle_rad : float
        Tip angle, rad (model.md), unwrapped.
    length_mm : float
        Length of the centreline, mm.
    """

    centreline_mm: NDArray[np.float64]
    tip_angle_rad: float
    length_mm: float


def to_world(
    frame: Frame, centreline: Centreline, tangent: Tangent, options: TrackerOptions
) -> World:
    """Undistort (if the lens is given) and convert the centreline and tip angle to mm.

    Parameters
    ----------
    frame : Frame
        The prepared frame (base pixel, scale, intrinsics).
    centreline : Centreline
        The refined centreline, px as seen.
    tangent : Tangent
        The tip tangent in the image.
    options : TrackerOptions
        ``distortion``.

    Returns
    -------
    World
    """
    uv = centreline.points.copy()
    uv[-1] = tangent.tip
    angle = tangent.angle  # image angle of the tip direction (du, dv) = (-sin, -cos)
    ahead = uv[-1] + np.array([-math.sin(angle), -math.cos(angle)])
    rig = frame.view.rig_of_image(np.vstack([uv, ahead[None, :]]))
    xy, ahead_mm = rig[:-1], rig[-1]
    xy[0] = (0.0, 0.0)  # the clamp exit is the origin by definition
    dx, dy = ahead_mm - xy[-1]
    nominal = angle - frame.start_angle  # the image angle relative to the clamp's direction
    tip_angle = nominal + wrap(math.atan2(-dx, dy) - nominal)
    length_mm = float(np.hypot(*np.diff(xy, axis=0).T).sum())
    return World(centreline_mm=xy, tip_angle_rad=tip_angle, length_mm=length_mm)
