"""Stage 5 of the tracker: from the image to the world frame (mm, model.md angles).

With ``TrackerOptions.distortion`` the refined centreline and the tip direction are
undistorted (the clamp exit is defined in the ideal image); then the mapping of
:mod:`amscr_ros.rig.camera` gives mm: ``x = (u - u0) / s``, ``y = (v0 - v) / s``, and an
image direction (du, dv) the model angle ``atan2(-du, -dv)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.cv_compat import undistort_pixels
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
    uv = centreline.points
    tip_angle = tangent.angle
    if options.distortion is not None:
        dtip = np.array([-math.sin(tip_angle), -math.cos(tip_angle)])
        both = undistort_pixels(np.vstack([uv, uv[-1:] + dtip]), frame.k_mat, options.distortion)
        uv, ahead = both[:-1], both[-1]
        du_t, dv_t = ahead - uv[-1]
        tip_angle = tip_angle + wrap(math.atan2(-du_t, -dv_t) - tip_angle)
        uv[0] = (frame.base_u, frame.base_v)  # the clamp exit is defined in the ideal image
    xy = frame.to_mm(uv[:, 0], uv[:, 1])
    length_mm = float(np.hypot(*np.diff(xy, axis=0).T).sum())
    return World(centreline_mm=xy, tip_angle_rad=tip_angle, length_mm=length_mm)
