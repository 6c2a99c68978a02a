"""Where the rig is in the image: the mapping between pixels and the jig plane (mm).

The rig frame is model.md's: origin at the clamp exit, +y along the straight robot, +x
to its right, angles from +y counter-clockwise. A camera sees it through a lens
(plumb_bob distortion ``d`` with intrinsic matrix ``k``) and a plane-to-image
homography ``h`` (rig mm -> ideal, undistorted pixels). Without a board the homography
is a similarity, fixed by three numbers a zero-field frame gives
(:mod:`amscr_ros.vision.calibration`): the base pixel ``(u0, v0)`` (the clamp exit in the
ideal image), the roll (the image angle of the rig's +y there, model convention: an
image direction (du, dv) has the angle ``atan2(-du, -dv)``) and the scale ``s`` px/mm::

    u = u0 + s (x cos roll - y sin roll)
    v = v0 - s (x sin roll + y cos roll)

With zero roll this is the mapping of :mod:`amscr_ros.rig.camera`. :class:`RigView`
holds one such mapping and converts both ways; the tracker measures in the image and
converts once, at the end (:mod:`amscr_ros.vision.world`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.vision.cv_compat import undistort_pixels

__all__ = ["RigView", "image_angle", "similarity_homography"]


def image_angle(du: float, dv: float) -> float:
    """Model angle (rad) of the image direction (du, dv): ``atan2(-du, -dv)``."""
    return math.atan2(-du, -dv)


def similarity_homography(
    base_u_px: float, base_v_px: float, roll_rad: float, px_per_mm: float
) -> NDArray[np.float64]:
    """The plane-to-image homography (3 x 3) of a camera square to the jig plane."""
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    return np.array(
        [
            [px_per_mm * c, -px_per_mm * s, base_u_px],
            [-px_per_mm * s, -px_per_mm * c, base_v_px],
            [0.0, 0.0, 1.0],
        ]
    )


@dataclass(frozen=True)
class RigView:
    """The mapping between this camera's pixels and the rig plane (module docstring).

    Parameters
    ----------
    width, height : int
        Image size, px.
    k : ndarray, shape (3, 3)
        Intrinsic matrix, px.
    d : tuple of float or None
        plumb_bob coefficients (k1, k2, p1, p2[, k3]); None: an ideal lens.
    h : ndarray, shape (3, 3)
        Homography from the rig plane (x, y, 1) mm to ideal pixels.
    """

    width: int
    height: int
    k: NDArray[np.float64]
    d: tuple[float, ...] | None
    h: NDArray[np.float64]

    @classmethod
    def of(cls, geometry: Any, distortion: tuple[float, ...] | None = None) -> RigView:
        """The view of a camera description (a ``CameraSpec`` or a ``CameraCalibration``).

        Reads ``width_px``, ``height_px``; the intrinsics from ``camera_matrix`` if there
        is one, else a pinhole of ``focal_px`` centred in the image; the lens from
        ``distortion`` (the argument, else the attribute, else none); the homography from
        ``homography`` if not None, else from ``base_u_px``, ``base_v_px``, ``px_per_mm``
        and ``roll_deg`` (0 if absent).
        """
        width, height = int(geometry.width_px), int(geometry.height_px)
        k = getattr(geometry, "camera_matrix", None)
        if k is None:
            f = float(geometry.focal_px)
            k = [[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]]
        d = distortion if distortion is not None else getattr(geometry, "distortion", None)
        if d is not None and not any(d):
            d = None
        h = getattr(geometry, "homography", None)
        if h is None:
            h = similarity_homography(
                float(geometry.base_u_px),
                float(geometry.base_v_px),
                math.radians(float(getattr(geometry, "roll_deg", 0.0))),
                float(geometry.px_per_mm),
            )
        return cls(
            width=width,
            height=height,
            k=np.asarray(k, dtype=np.float64).reshape(3, 3),
            d=None if d is None else tuple(float(x) for x in d),
            h=np.asarray(h, dtype=np.float64).reshape(3, 3),
        )

    # -- the two directions ------------------------------------------------------------
    def ideal_of_rig(self, xy_mm: ArrayLike) -> NDArray[np.float64]:
        """Ideal (undistorted) pixels (n, 2) of rig points (n, 2) mm."""
        p = np.asarray(xy_mm, dtype=np.float64).reshape(-1, 2)
        q = self.h @ np.vstack([p.T, np.ones(len(p))])
        return np.asarray((q[:2] / q[2]).T, dtype=np.float64)

    def image_of_rig(self, xy_mm: ArrayLike) -> NDArray[np.float64]:
        """Pixels (n, 2) where the camera sees rig points (n, 2) mm, through the lens."""
        ideal = self.ideal_of_rig(xy_mm)
        if self.d is None:
            return ideal
        rays = np.linalg.solve(self.k, np.vstack([ideal.T, np.ones(len(ideal))])).T
        seen, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), self.k, np.asarray(self.d))
        return np.asarray(seen, dtype=np.float64).reshape(-1, 2)

    def ideal_of_image(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Ideal pixels (n, 2) of image pixels (n, 2): undistorted, if there is a lens."""
        p = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if self.d is None:
            return p
        return undistort_pixels(p, self.k, self.d)

    def rig_of_ideal(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Rig points (n, 2) mm of ideal pixels (n, 2)."""
        p = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        q = np.linalg.solve(self.h, np.vstack([p.T, np.ones(len(p))]))
        return np.asarray((q[:2] / q[2]).T, dtype=np.float64)

    def rig_of_image(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Rig points (n, 2) mm seen at image pixels (n, 2)."""
        return self.rig_of_ideal(self.ideal_of_image(uv))

    # -- the clamp exit ----------------------------------------------------------------
    def base(self) -> tuple[float, float, float, float]:
        """The clamp exit as seen: (u, v) px, the image angle of +y there (rad), and px/mm."""
        step = 0.5
        pts = self.image_of_rig([[0.0, 0.0], [0.0, step]])
        du, dv = pts[1] - pts[0]
        return float(pts[0, 0]), float(pts[0, 1]), image_angle(du, dv), math.hypot(du, dv) / step

    @property
    def roll_rad(self) -> float:
        """Image angle of the rig's +y at the clamp exit, in the ideal image (rad)."""
        pts = self.ideal_of_rig([[0.0, 0.0], [0.0, 1.0]])
        du, dv = pts[1] - pts[0]
        return image_angle(du, dv)

    @property
    def px_per_mm(self) -> float:
        """Scale along the rig's +y at the clamp exit, in the ideal image (px/mm)."""
        pts = self.ideal_of_rig([[0.0, 0.0], [0.0, 1.0]])
        return float(np.hypot(*(pts[1] - pts[0])))
