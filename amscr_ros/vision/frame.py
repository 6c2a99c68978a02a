"""Stage 0 of the tracker: the frame, checked and turned into a darkness map.

:func:`prepare_frame` checks the image (a uint8 numpy array of the camera's size, mono
(H, W) or colour (H, W, 1|3|4), converted), estimates the background by a grey-level
closing (wider than the robot) of a 4x downsampled frame, smoothed and scaled back up,
and returns the *darkness* ``(background - I) / background``: ~0 on the background and
~1 - robot/background on the robot, whatever the lighting gradient, vignette or glare.
The clamp block (and a thin band above its top edge, beside the robot) is removed. The
result, :class:`Frame`, carries the pixel geometry every later stage needs.

The camera description is read by attribute (:class:`CameraGeometry`), so this module
needs no rig import: pass a :class:`~amscr_ros.rig.camera.CameraSpec` or anything with
the same fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.errors import TrackerOptionsError
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.result import Invalid

__all__ = ["CameraGeometry", "Frame", "check_geometry", "prepare_frame", "sample"]

MIN_BACKGROUND_GREY = 16.0
"""Darkest usable background (grey levels): below it the frame has no backlight."""


class CameraGeometry(Protocol):
    """What the tracker reads of the camera (a ``CameraSpec`` has all of it).

    Read-only: a frozen dataclass such as ``CameraSpec`` satisfies it.
    """

    @property
    def width_px(self) -> int: ...
    @property
    def height_px(self) -> int: ...
    @property
    def px_per_mm(self) -> float: ...
    @property
    def base_u_px(self) -> float: ...
    @property
    def base_v_px(self) -> float: ...
    @property
    def focal_px(self) -> float: ...
    @property
    def robot_width_mm(self) -> float: ...
    @property
    def clamp_block_width_mm(self) -> float: ...
    @property
    def clamp_block_length_mm(self) -> float: ...


_GEOMETRY_FIELDS = (
    "width_px",
    "height_px",
    "px_per_mm",
    "base_u_px",
    "base_v_px",
    "focal_px",
    "robot_width_mm",
    "clamp_block_width_mm",
    "clamp_block_length_mm",
)


def check_geometry(spec: object) -> None:
    """Raise :class:`TrackerOptionsError` if ``spec`` lacks a :class:`CameraGeometry` field."""
    missing = [name for name in _GEOMETRY_FIELDS if not hasattr(spec, name)]
    if missing:
        raise TrackerOptionsError(
            f"spec must describe the camera (a CameraSpec); missing: {', '.join(missing)}"
        )


@dataclass(frozen=True)
class Frame:
    """A frame ready to measure: its darkness map and the pixel geometry of the camera.

    Parameters
    ----------
    dark : ndarray of float32, shape (H, W)
        Darkness ``(background - I) / background`` with the clamp removed.
    width, height : int
        Image size, px.
    px_per_mm : float
        Scale, px/mm.
    robot_width_px, radius_px : float
        Robot width and half width, px.
    base_u, base_v : float
        The clamp exit in the ideal (undistorted) image, px: the origin of the world frame.
    start_u, start_v : float
        The clamp exit in this image (moved by the lens distortion if there is one), px.
    k_mat : ndarray, shape (3, 3)
        Pinhole intrinsic matrix, px.
    clamp_block_width_mm : float
        Width of the clamp block, mm.
    """

    dark: NDArray[np.float32]
    width: int
    height: int
    px_per_mm: float
    robot_width_px: float
    radius_px: float
    base_u: float
    base_v: float
    start_u: float
    start_v: float
    k_mat: NDArray[np.float64]
    clamp_block_width_mm: float

    def to_mm(self, uu: NDArray[np.float64], vv: NDArray[np.float64]) -> NDArray[np.float64]:
        """Image points (px, as seen) to mm from the base pixel, shape (k, 2); no undistortion."""
        s = self.px_per_mm
        return np.stack([(uu - self.base_u) / s, (self.base_v - vv) / s], axis=-1)


def prepare_frame(image: object, spec: CameraGeometry, options: TrackerOptions) -> Frame | Invalid:
    """Check ``image`` and build its :class:`Frame`, or say why it cannot be used.

    Parameters
    ----------
    image : object
        The camera frame; anything but a uint8 array of the camera's size is refused.
    spec : CameraGeometry
        The camera (size, scale, base pixel, robot width, clamp block, focal length).
    options : TrackerOptions
        Only ``distortion`` is read (where the lens puts the clamp exit).

    Returns
    -------
    Frame or Invalid
        Invalid for a wrong type, dtype, shape or size, or a background darker than
        :data:`MIN_BACKGROUND_GREY`.
    """
    width, height = int(spec.width_px), int(spec.height_px)
    gray, why = _as_mono(image, (height, width))
    if gray is None:
        return Invalid(why)
    s = float(spec.px_per_mm)
    w_px = float(spec.robot_width_mm) * s
    dark, bg_level = _darkness(gray, w_px)
    if bg_level < MIN_BACKGROUND_GREY:
        return Invalid(f"image too dark: background {bg_level:.0f} grey levels (no backlight?)")
    u0, v0 = float(spec.base_u_px), float(spec.base_v_px)
    k_mat = np.array(
        [
            [spec.focal_px, 0.0, (width - 1) / 2.0],
            [0.0, spec.focal_px, (height - 1) / 2.0],
            [0.0, 0.0, 1.0],
        ]
    )
    start_u, start_v = u0, v0
    if options.distortion is not None:
        # the clamp exit is at the base pixel of the ideal image; find it in the distorted one
        ray = np.array([[(u0 - k_mat[0, 2]) / k_mat[0, 0], (v0 - k_mat[1, 2]) / k_mat[1, 1], 1.0]])
        seen = cv2.projectPoints(
            ray, np.zeros(3), np.zeros(3), k_mat, np.asarray(options.distortion)
        )[0]
        start_u, start_v = (float(x) for x in seen.reshape(2))
    _remove_clamp(dark, spec, w_px, start_u, start_v)
    return Frame(
        dark=dark,
        width=width,
        height=height,
        px_per_mm=s,
        robot_width_px=w_px,
        radius_px=0.5 * w_px,
        base_u=u0,
        base_v=v0,
        start_u=start_u,
        start_v=start_v,
        k_mat=k_mat,
        clamp_block_width_mm=float(spec.clamp_block_width_mm),
    )


# ---------------------------------------------------------------------- kernels
def _as_mono(image: object, shape: tuple[int, int]) -> tuple[NDArray[np.uint8] | None, str]:
    """The frame as a 2-D uint8 array, or None and the reason it cannot be used."""
    if not isinstance(image, np.ndarray):
        return None, f"image is a {type(image).__name__}, not a numpy array"
    if image.dtype != np.uint8:
        return None, f"image dtype is {image.dtype}, expected uint8 (mono8)"
    if image.size == 0:
        return None, f"empty image (shape {image.shape})"
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    elif image.ndim == 3 and image.shape[2] in (3, 4):
        code = cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        image = cv2.cvtColor(np.ascontiguousarray(image), code)
    elif image.ndim != 2:
        return None, f"image must be (H, W) or (H, W, 1|3|4), got shape {image.shape}"
    if image.shape != shape:
        return None, f"image shape {image.shape} does not match the camera {shape}"
    return np.ascontiguousarray(image), ""


def _darkness(gray: NDArray[np.uint8], robot_width_px: float) -> tuple[NDArray[np.float32], float]:
    """``1 - I / background`` (float32, (H, W)) and the median background grey level."""
    h, w = gray.shape
    f = 4
    small = cv2.resize(gray, (max(1, w // f), max(1, h // f)), interpolation=cv2.INTER_AREA)
    k = 2 * int(math.ceil(1.5 * robot_width_px / f)) + 1
    kernel = np.ones((k, k), np.uint8)
    bg_small = cv2.blur(cv2.erode(cv2.dilate(small, kernel), kernel), (3, 3))
    bg_level = float(np.median(bg_small))
    bg = cv2.resize(bg_small, (w, h), interpolation=cv2.INTER_LINEAR)
    # (bg - I) / bg in OpenCV (int16 difference, float32 quotient; x / 0 gives 0)
    dark = cv2.divide(
        cv2.subtract(bg, gray, dtype=cv2.CV_16S), bg.astype(np.int16), dtype=cv2.CV_32F
    )
    return cast(NDArray[np.float32], dark), bg_level  # CV_32F asked for


def _remove_clamp(
    dark: NDArray[np.float32],
    geom: CameraGeometry,
    robot_width_px: float,
    exit_u: float,
    exit_v: float,
) -> None:
    """Zero the darkness of the clamp block (and of a band beside the robot above it).

    ``(exit_u, exit_v)`` is the clamp exit in this image (the base pixel, moved by the
    lens distortion if there is one).
    """
    s = geom.px_per_mm
    h, w = dark.shape
    margin = 0.5 * s + 1.0
    half = 0.5 * geom.clamp_block_width_mm * s + margin
    u_lo = max(0, int(math.floor(exit_u - half)))
    u_hi = min(w, int(math.ceil(exit_u + half)) + 1)
    v_top = int(math.floor(exit_v)) + 1
    v_bot = min(h, int(math.ceil(exit_v + geom.clamp_block_length_mm * s + margin)) + 1)
    dark[max(0, v_top) : v_bot, u_lo:u_hi] = 0.0
    band_top = max(0, int(math.floor(exit_v - margin)))
    corridor = robot_width_px
    left_hi = max(u_lo, int(math.floor(exit_u - corridor)))
    right_lo = min(u_hi, int(math.ceil(exit_u + corridor)) + 1)
    dark[band_top : max(0, v_top), u_lo:left_hi] = 0.0
    dark[band_top : max(0, v_top), right_lo:u_hi] = 0.0


def sample(
    dark: NDArray[np.float32], u: NDArray[np.float64], v: NDArray[np.float64]
) -> NDArray[np.float32]:
    """Bilinear samples of ``dark`` at (u, v) (any equal shapes, 2-D); 0 outside."""
    out = cv2.remap(
        dark,
        u.astype(np.float32),
        v.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    return cast(NDArray[np.float32], out)  # remap keeps the source's dtype
