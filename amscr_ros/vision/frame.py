"""Stage 0 of the tracker: the frame, checked and turned into a foreground map.

:func:`prepare_frame` checks the image (a uint8 numpy array of the camera's size, mono
(H, W) or colour (H, W, 1|3|4)) and returns a :class:`Frame`: the *foreground* map
``fg`` (float32, (H, W)): ~0 on the background and ~1 on the robot where it leaves the
clamp, whatever the polarity (a dark rod on a light sheet or a light rod on a dark one),
the colours, the lighting gradient or the sheet's texture, with the clamp removed; and
the geometry every later stage needs (:class:`~amscr_ros.vision.geometry.RigView`, the
clamp exit as seen, px/mm, the robot's width in px).

How the map is made
-------------------
1. The robot leaves the clamp at the clamp exit along the rig's +y (it is clamped), so
   the first millimetre above the exit is robot and the sides beside it are sheet:
   their colours (BGR, or grey) give the *contrast axis* (robot minus sheet) and the
   contrast. Colour frames are projected on that axis (a dark rod on a green mat, a red
   rod on a blue sheet), grey frames are used as they are; in both the robot is then the
   brighter side (``polarity``: found, or given by ``TrackerOptions.polarity``).
2. The local sheet level is a grey-level opening (wider than the robot) of a 4x
   downsampled copy, smoothed and scaled back up: the robot and anything as thin is
   removed, the lighting gradient, vignette and glare are kept.
3. ``fg = (channel - sheet) / contrast``; for a dark robot on a grey frame the contrast
   follows the local sheet level (a flat field: ``1 - I / sheet`` up to a constant), so
   a backlight's gradient does not change the robot's level.
4. With ``TrackerOptions.line_filter`` > 0, a grey-level opening of ``fg`` no wider than
   that fraction of the robot's width removes thinner bright structures: the lines of
   graph paper or a cutting mat (the robot's edges are kept: an opening returns a
   monotonic edge unchanged).
5. The clamp block (and a thin band above its top edge, beside the robot) is zeroed.

The camera description is read by attribute (a
:class:`~amscr_ros.rig.camera.CameraSpec`, a
:class:`~amscr_ros.vision.calibration.CameraCalibration`, or anything with the fields of
:class:`CameraGeometry`), so this module needs no rig import.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.errors import TrackerOptionsError
from amscr_ros.vision.geometry import RigView
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.result import Invalid

__all__ = [
    "CameraGeometry",
    "Frame",
    "check_geometry",
    "foreground_map",
    "prepare_frame",
    "sample",
]

MIN_FRAME_GREY = 16.0
"""A frame whose brightest 1 % is darker than this (grey levels) has no light."""

MIN_SNR = 5.0
"""Least contrast of the robot at the clamp exit, in standard deviations of the noise."""

BASE_SAMPLE_MM = (0.3, 1.2)
"""Where the robot is sampled above the clamp exit (along +y), mm."""


class CameraGeometry(Protocol):
    """What the tracker reads of the camera (a ``CameraSpec`` has all of it).

    Read-only: a frozen dataclass such as ``CameraSpec`` satisfies it. A camera
    calibration adds ``roll_deg``, ``camera_matrix``, ``distortion`` and ``homography``
    (see :class:`~amscr_ros.vision.geometry.RigView`).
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
    """A frame ready to measure: its foreground map and the pixel geometry of the rig.

    Parameters
    ----------
    fg : ndarray of float32, shape (H, W)
        Foreground: ~0 on the sheet, ~1 on the robot at the clamp exit; clamp zeroed.
    view : RigView
        Pixels <-> rig plane (mm).
    width, height : int
        Image size, px.
    start_u, start_v : float
        The clamp exit as seen in this image, px.
    start_angle : float
        Image angle (rad, model convention) of the rig's +y at the clamp exit.
    px_per_mm : float
        Scale at the clamp exit, px/mm.
    robot_width_px, radius_px : float
        Robot width and half width, px.
    clamp_block_width_mm : float
        Width of the clamp block, mm.
    polarity : {"dark", "light"}
        Whether the robot is darker or lighter than the sheet (in luminance, or along
        the colour axis for colour frames).
    contrast : float
        The robot's contrast at the clamp exit, ``|robot - sheet| / max(robot, sheet)``.
    noise : float
        Standard deviation of the pixel noise in ``fg`` units (estimated).
    """

    fg: NDArray[np.float32]
    view: RigView
    width: int
    height: int
    start_u: float
    start_v: float
    start_angle: float
    px_per_mm: float
    robot_width_px: float
    radius_px: float
    clamp_block_width_mm: float
    polarity: Literal["dark", "light"]
    contrast: float
    noise: float

    def to_mm(self, uu: NDArray[np.float64], vv: NDArray[np.float64]) -> NDArray[np.float64]:
        """Image points (px, as seen) to rig points (k, 2) mm."""
        return self.view.rig_of_image(np.stack([uu, vv], axis=-1))

    def local(self, u: float, v: float) -> tuple[float, float]:
        """(x, y) px of an image point in the rig's axes at the clamp exit (+y along it)."""
        a = self.start_angle
        du, dv = u - self.start_u, v - self.start_v
        return du * math.cos(a) - dv * math.sin(a), -du * math.sin(a) - dv * math.cos(a)


def prepare_frame(image: object, spec: CameraGeometry, options: TrackerOptions) -> Frame | Invalid:
    """Check ``image`` and build its :class:`Frame`, or say why it cannot be used.

    Parameters
    ----------
    image : object
        The camera frame; anything but a uint8 array of the camera's size is refused.
    spec : CameraGeometry
        The camera (size, the rig frame in it, robot width, clamp block).
    options : TrackerOptions
        ``distortion`` (overrides the camera's), ``polarity``, ``line_filter``,
        ``min_contrast``.

    Returns
    -------
    Frame or Invalid
        Invalid for a wrong type, dtype, shape or size, a frame without light, or no
        robot with enough contrast at the clamp exit.
    """
    width, height = int(spec.width_px), int(spec.height_px)
    img, why = _as_image(image, (height, width))
    if img is None:
        return Invalid(why)
    view = RigView.of(spec, options.distortion)
    start_u, start_v, start_angle, s = view.base()
    w_px = float(spec.robot_width_mm) * s
    if float(np.percentile(img[:: max(1, height // 64), :: max(1, width // 64)], 99)) < (
        MIN_FRAME_GREY
    ):
        return Invalid(f"image too dark: 99 % of it below {MIN_FRAME_GREY:g} grey levels")
    probe = _BaseProbe.of(start_u, start_v, start_angle, s, w_px)
    rod_c, sheet_c = probe.colours(img)
    axis = rod_c - sheet_c
    if options.polarity != "auto":
        brighter = float(np.mean(axis)) > 0.0
        if brighter != (options.polarity == "light"):
            axis = -axis  # the robot is not where the given polarity says: no contrast
    if img.ndim == 3:
        norm = float(np.linalg.norm(axis))
        unit = axis / norm if norm > 1e-6 else np.full(3, -1.0 / math.sqrt(3.0))
        chan = np.asarray(
            cv2.transform(img.astype(np.float32), unit.astype(np.float32)[None, :]),
            dtype=np.float32,
        )
        rod_l, sheet_l = float(rod_c @ unit), float(sheet_c @ unit)
        lum_rod, lum_sheet = float(rod_c.mean()), float(sheet_c.mean())
    else:
        sign = 1.0 if float(axis[0]) >= 0.0 else -1.0
        chan = img.astype(np.float32) * np.float32(sign)
        rod_l, sheet_l = sign * float(rod_c[0]), sign * float(sheet_c[0])
        lum_rod, lum_sheet = float(rod_c[0]), float(sheet_c[0])
    polarity: Literal["dark", "light"] = "dark" if lum_rod < lum_sheet else "light"
    if options.polarity != "auto":
        polarity = options.polarity
    delta = rod_l - sheet_l  # > 0 when the robot is found
    noise_grey = _noise_sigma(img)
    contrast = abs(lum_rod - lum_sheet) / max(lum_rod, lum_sheet, 1.0)
    if img.ndim == 3:
        contrast = delta / max(lum_rod, lum_sheet, 1.0)
    if delta <= 0.0 or contrast < options.min_contrast or delta < MIN_SNR * noise_grey:
        return Invalid(
            "no robot at the clamp exit "
            f"(contrast {max(contrast, 0.0):.2f}, {max(delta, 0.0) / max(noise_grey, 1e-9):.1f} "
            f"x the noise; needs {options.min_contrast:g} and {MIN_SNR:g} x)"
        )
    ratio = img.ndim == 2 and polarity == "dark"
    fg = foreground_map(chan, w_px, contrast if ratio else delta, ratio=ratio)
    if options.line_filter > 0.0:
        k = int(options.line_filter * w_px) | 1
        if k >= 3:
            kernel = np.ones((k, k), np.uint8)
            fg = np.asarray(cv2.morphologyEx(fg, cv2.MORPH_OPEN, kernel), dtype=np.float32)
    # below the sheet is never the robot: a mat's light lines (or a highlight on the
    # sheet) beside a dark robot would otherwise make its edges look stronger there
    np.maximum(fg, np.float32(0.0), out=fg)
    _remove_clamp(fg, start_u, start_v, start_angle, s, w_px, spec)
    return Frame(
        fg=fg,
        view=view,
        width=width,
        height=height,
        start_u=start_u,
        start_v=start_v,
        start_angle=start_angle,
        px_per_mm=s,
        robot_width_px=w_px,
        radius_px=0.5 * w_px,
        clamp_block_width_mm=float(spec.clamp_block_width_mm),
        polarity=polarity,
        contrast=contrast,
        noise=noise_grey / delta,
    )


# ---------------------------------------------------------------------- kernels
def _as_image(image: object, shape: tuple[int, int]) -> tuple[NDArray[np.uint8] | None, str]:
    """The frame as (H, W) or (H, W, 3) uint8 (BGR), or None and the reason it is unusable."""
    if not isinstance(image, np.ndarray):
        return None, f"image is a {type(image).__name__}, not a numpy array"
    if image.dtype != np.uint8:
        return None, f"image dtype is {image.dtype}, expected uint8 (mono8)"
    if image.size == 0:
        return None, f"empty image (shape {image.shape})"
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    elif image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGRA2BGR)
    elif not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        return None, f"image must be (H, W) or (H, W, 1|3|4), got shape {image.shape}"
    if image.shape[:2] != shape:
        return None, f"image shape {image.shape[:2]} does not match the camera {shape}"
    out = np.ascontiguousarray(image, dtype=np.uint8)
    if out.ndim == 3 and _is_grey(out):
        out = np.ascontiguousarray(out[:, :, 0])
    return out, ""


def _is_grey(image: NDArray[np.uint8]) -> bool:
    """Whether a BGR frame is grey (its channels equal, on a sparse sample)."""
    sub = image[::7, ::7]
    return bool(
        np.array_equal(sub[..., 0], sub[..., 1]) and np.array_equal(sub[..., 1], sub[..., 2])
    )


@dataclass(frozen=True)
class _BaseProbe:
    """Sample points of the robot just above the clamp exit and of the sheet beside it."""

    rod_u: NDArray[np.float32]
    rod_v: NDArray[np.float32]
    sheet_u: NDArray[np.float32]
    sheet_v: NDArray[np.float32]

    @classmethod
    def of(cls, u0: float, v0: float, angle: float, s: float, w_px: float) -> _BaseProbe:
        du, dv = -math.sin(angle), -math.cos(angle)  # along +y
        nu, nv = math.cos(angle), -math.sin(angle)  # along +x
        lo, hi = BASE_SAMPLE_MM[0] * s, max(BASE_SAMPLE_MM[1] * s, BASE_SAMPLE_MM[0] * s + 3.0)
        along = np.linspace(lo, hi, 7)
        lat = np.array([-0.15, 0.0, 0.15]) * w_px
        a, b = np.meshgrid(along, lat)
        side = 0.5 * w_px + np.array([max(3.0, 0.6 * s), max(4.5, 1.0 * s), max(6.0, 1.5 * s)])
        sa, sb = np.meshgrid(along, np.concatenate([-side, side]))
        return cls(
            rod_u=(u0 + a * du + b * nu).astype(np.float32).reshape(1, -1),
            rod_v=(v0 + a * dv + b * nv).astype(np.float32).reshape(1, -1),
            sheet_u=(u0 + sa * du + sb * nu).astype(np.float32).reshape(1, -1),
            sheet_v=(v0 + sa * dv + sb * nv).astype(np.float32).reshape(1, -1),
        )

    def colours(self, img: NDArray[np.uint8]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Median colour (C,) of the robot and of the sheet (C = 1 or 3 channels)."""

        def at(u: NDArray[np.float32], v: NDArray[np.float32]) -> NDArray[np.float64]:
            vals = cv2.remap(img, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            return np.asarray(vals, dtype=np.float64).reshape(u.size, -1)

        return np.median(at(self.rod_u, self.rod_v), axis=0), np.median(
            at(self.sheet_u, self.sheet_v), axis=0
        )


def _noise_sigma(img: NDArray[np.uint8]) -> float:
    """Pixel noise (grey levels, rms) from horizontal differences on a sparse set of rows."""
    rows = img[:: max(1, img.shape[0] // 48)].astype(np.float32)
    if rows.ndim == 3:
        rows = rows.mean(axis=2)
    d = np.diff(rows, axis=1).ravel()
    mad = float(np.median(np.abs(d - np.median(d))))
    return max(mad / 0.6745 / math.sqrt(2.0), 0.5)


def foreground_map(
    chan: NDArray[np.float32], robot_width_px: float, scale: float, *, ratio: bool
) -> NDArray[np.float32]:
    """``(chan - sheet) / scale`` (the robot brighter in ``chan``), float32 (H, W).

    ``sheet`` is a grey opening of a 4x downsampled copy with a kernel 1.5 robot widths
    wide. With ``ratio`` (a dark robot on a grey frame: ``chan`` is minus the
    intensity), the difference is divided by the local sheet intensity too (a flat
    field) and ``scale`` is the robot's relative contrast at the clamp exit; otherwise
    ``scale`` is its contrast in grey levels. Either way the robot is ~1 at the exit.
    """
    h, w = chan.shape
    f = 4
    # thin lines of the other polarity (a cutting mat's light lines beside a dark robot:
    # dark in ``chan``) are closed first, so that the sheet estimate does not dip along
    # them and leave a ghost of foreground on both sides of every line
    t = max(3, int(0.3 * robot_width_px) | 1)
    closed = cv2.morphologyEx(chan, cv2.MORPH_CLOSE, np.ones((t, t), np.uint8))
    small = cv2.resize(closed, (max(1, w // f), max(1, h // f)), interpolation=cv2.INTER_AREA)
    k = 2 * int(math.ceil(1.5 * robot_width_px / f)) + 1
    kernel = np.ones((k, k), np.uint8)
    sheet_small = cv2.blur(cv2.dilate(cv2.erode(small, kernel), kernel), (3, 3))
    sheet = cv2.resize(sheet_small, (w, h), interpolation=cv2.INTER_LINEAR)
    diff = np.asarray(cv2.subtract(chan, sheet), dtype=np.float32)
    if ratio:
        # chan = -I, so -sheet is the sheet's intensity: (sheet_I - I) / sheet_I / contrast
        level = np.maximum(-np.asarray(sheet, dtype=np.float32), np.float32(1.0))
        return np.asarray(diff / (level * np.float32(scale)), dtype=np.float32)
    return np.asarray(diff * np.float32(1.0 / scale), dtype=np.float32)


def _remove_clamp(
    fg: NDArray[np.float32],
    exit_u: float,
    exit_v: float,
    angle: float,
    s: float,
    robot_width_px: float,
    geom: CameraGeometry,
) -> None:
    """Zero the clamp block (and a band beside the robot above its top edge), in place.

    The block is ``|x| <= w / 2``, ``y <= 0`` in the rig's axes at the clamp exit (as
    seen: the exit ``(exit_u, exit_v)`` and the direction ``angle`` of +y there), plus a
    margin of half a mm and a pixel.
    """
    h, w = fg.shape
    margin = 0.5 * s + 1.0
    half = 0.5 * geom.clamp_block_width_mm * s + margin
    depth = geom.clamp_block_length_mm * s + margin
    reach = math.hypot(half, depth) + 2.0
    u_lo, u_hi = max(0, int(exit_u - reach)), min(w, int(exit_u + reach) + 2)
    v_lo, v_hi = max(0, int(exit_v - reach)), min(h, int(exit_v + reach) + 2)
    if u_lo >= u_hi or v_lo >= v_hi:
        return
    vv, uu = np.mgrid[v_lo:v_hi, u_lo:u_hi].astype(np.float64)
    du, dv = uu - exit_u, vv - exit_v
    x = du * math.cos(angle) - dv * math.sin(angle)
    y = -du * math.sin(angle) - dv * math.cos(angle)
    block = (np.abs(x) <= half) & (y < -0.5) & (y >= -depth)
    band = (np.abs(x) <= half) & (np.abs(x) >= robot_width_px) & (y >= -0.5) & (y <= margin)
    fg[v_lo:v_hi, u_lo:u_hi][block | band] = 0.0


def sample(
    fg: NDArray[np.float32], u: NDArray[np.float64], v: NDArray[np.float64]
) -> NDArray[np.float32]:
    """Bilinear samples of ``fg`` at (u, v) (any equal shapes, 2-D); 0 outside."""
    out = cv2.remap(
        fg,
        u.astype(np.float32),
        v.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    return cast(NDArray[np.float32], out)  # remap keeps the source's dtype
