"""Tip measurement: the tip angle and position of the robot from one top-view frame.

The frame geometry is the one of :mod:`amscr_ros.rig.camera` (model.md conventions):
``u = u0 + s * x_mm``, ``v = v0 - s * y_mm`` with ``s = px_per_mm`` and the clamp exit at
the base pixel ``(u0, v0)``; an image direction (du, dv) has the model angle
``atan2(-du, -dv)``. The robot is dark on a light background (a backlit top view) and
leaves the clamp at the base pixel along +y (up in the image). The camera description is
read by attribute (:class:`CameraGeometry`), so this module needs no rig import: pass a
:class:`~amscr_ros.rig.camera.CameraSpec` or anything with the same fields.

Algorithm (:func:`measure_tip`)
-------------------------------
1. Input checks: a uint8 numpy array of the camera's size, mono (H, W) or colour
   (H, W, 1|3|4, converted); anything else is an invalid measurement with a reason.
2. Flat field: the background is estimated by a grey-level closing (wider than the
   robot) of a 4x downsampled frame, smoothed and scaled back up; the *darkness*
   ``(background - I) / background`` is ~0 on the background and ~1 - robot/background
   on the robot, whatever the lighting gradient, vignette or glare. The clamp block (and
   a thin band above its top edge, beside the robot) is removed.
3. Coarse centreline by marching from the clamp exit (start angle 0: clamped along +y).
   Each step predicts the next centre ``step_mm`` ahead, extrapolating the curvature,
   samples the darkness across the robot there (bilinear, three rows averaged), finds
   the dark runs at half the local peak, takes the one nearest the prediction and moves
   the point to its darkness centroid. The direction is carried from step to step, so
   the angle accumulates continuously: a robot curled to 200 deg gives 200 deg, not
   -160 deg. The march stops where the robot fades or narrows (the round cap), and
   fails with a reason where it leaves the frame, runs into the clamp, widens (the
   robot touches itself or a dark object), splits (two branches) or turns implausibly.
4. Tip: the half-level crossing along the extrapolated centreline past the last
   centre, minus the cap radius (half the robot width; ``tip_cap="flat"`` for a cut end).
5. Refinement, vectorized: cross-sections every ``refine_spacing_mm`` along the coarse
   centreline move each point onto the darkness centroid (raw darkness, so the centroid
   is linear in the grey levels and unbiased by noise).
6. Tip angle: chords ``chord_mm`` long over the last ``fit_window_mm``, unwrapped from the
   clamp, give a quadratic angle profile; from that reference curve, every pixel of the
   band near the tip gets curvilinear coordinates and a weighted least-squares cubic of
   the band's offset corrects the tangent at the tip (:func:`_pixel_tangent`: it uses
   hundreds of pixels instead of a few cross-sections, so pixel-phase errors average
   out). A correction beyond :data:`MAX_PIXEL_CORRECTION` is not trusted (the chord
   estimate is kept, with a lower confidence).
7. With ``TrackerOptions.distortion``, the clamp exit is looked for where the lens puts
   it, and the centreline and the tip direction are undistorted before conversion to mm.
8. Sanity: the visible length must match ``expected_length_mm`` within
   ``length_tolerance_mm`` (an occluded or cut-off tip is refused instead of reported).

``previous_tip_angle_rad`` is only a tie-breaker: when two separate dark runs across the
robot are equally close to the predicted path, the one that moves the angle toward the
previous tip angle is taken (and the confidence halved); without it such a frame is
invalid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Protocol, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.cv_compat import undistort_pixels
from amscr_ros.vision.errors import TrackerOptionsError

__all__ = ["CameraGeometry", "TipResult", "TrackerOptions", "measure_tip"]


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


def _option_error(name: str, value: object, allowed: str) -> TrackerOptionsError:
    return TrackerOptionsError(f"TrackerOptions.{name}={value!r} out of range; allowed: {allowed}")


def _check_number(
    name: str, value: object, low: float, high: float, *, low_open: bool = False
) -> None:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )
    if ok:
        x = float(value)  # type: ignore[arg-type]
        ok = math.isfinite(x) and (x > low if low_open else x >= low) and x <= high
    if not ok:
        raise _option_error(name, value, f"{'(' if low_open else '['}{low:g}, {high:g}]")


@dataclass(frozen=True)
class TrackerOptions:
    """Tuning of :func:`measure_tip` (the defaults suit the default camera and robot).

    Parameters
    ----------
    step_mm : float
        Marching step of the coarse centreline, mm, in [0.1, 5].
    refine_spacing_mm : float
        Spacing of the refined centreline points, mm, in [0.02, 5].
    fit_window_mm : float
        Length of the tip end over which the tip angle is fitted, mm, in [0.5, 20].
        A shorter window follows fast curvature changes, a longer one averages noise;
        for a robot drawn as a coarse polyline keep it within the last segment.
    chord_mm : float
        Chord length of the first (centreline) estimate of the tip angle, mm, in [0.05, 10].
    expected_length_mm : float or None
        Free length of the robot, mm, in (0, 1000]; a visible centreline that differs by
        more than ``length_tolerance_mm`` is refused (occluded tip). None: no check.
    length_tolerance_mm : float
        Allowed length difference, mm, in (0, 1000].
    min_contrast : float
        Least darkness ``1 - robot/background`` of a usable robot, in (0, 1).
    max_width_ratio : float
        Widest cross-section accepted, in robot widths, in (1, 5]; wider is ambiguous.
    max_turn_deg : float
        Largest turn of the centreline within one step, deg, in (0, 90].
    tip_cap : {"round", "flat"}
        Shape of the free end: round (the end of the centreline is half a width inside
        the outline) or flat (cut square).
    distortion : tuple of float or None
        plumb_bob coefficients (k1, k2, p1, p2[, k3]) of the lens (CameraInfo ``d``);
        the centreline is undistorted before it is converted to mm. None: ideal lens.
    """

    step_mm: float = 1.0
    refine_spacing_mm: float = 0.25
    fit_window_mm: float = 4.0
    chord_mm: float = 1.0
    expected_length_mm: float | None = 25.0
    length_tolerance_mm: float = 1.0
    min_contrast: float = 0.25
    max_width_ratio: float = 1.6
    max_turn_deg: float = 40.0
    tip_cap: Literal["round", "flat"] = "round"
    distortion: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        _check_number("step_mm", self.step_mm, 0.1, 5.0)
        _check_number("refine_spacing_mm", self.refine_spacing_mm, 0.02, 5.0)
        _check_number("fit_window_mm", self.fit_window_mm, 0.5, 20.0)
        _check_number("chord_mm", self.chord_mm, 0.05, 10.0)
        if self.expected_length_mm is not None:
            _check_number(
                "expected_length_mm", self.expected_length_mm, 0.0, 1000.0, low_open=True
            )
        _check_number("length_tolerance_mm", self.length_tolerance_mm, 0.0, 1000.0, low_open=True)
        _check_number("min_contrast", self.min_contrast, 0.0, 0.999, low_open=True)
        _check_number("max_width_ratio", self.max_width_ratio, 1.0, 5.0, low_open=True)
        _check_number("max_turn_deg", self.max_turn_deg, 0.0, 90.0, low_open=True)
        if self.tip_cap not in ("round", "flat"):
            raise _option_error("tip_cap", self.tip_cap, "'round' or 'flat'")
        if self.distortion is not None:
            try:
                d = tuple(float(x) for x in self.distortion)
            except (TypeError, ValueError) as err:
                raise _option_error(
                    "distortion", self.distortion, "4 or 5 finite numbers"
                ) from err
            if len(d) not in (4, 5) or not all(math.isfinite(x) for x in d):
                raise _option_error("distortion", self.distortion, "4 or 5 finite numbers")
            object.__setattr__(self, "distortion", d)


def _empty_centreline() -> NDArray[np.float64]:
    return np.zeros((0, 2))


@dataclass(frozen=True)
class TipResult:
    """One tip measurement (the fields of amscr_msgs/TipMeasurement, plus debugging).

    Parameters
    ----------
    valid : bool
        False when the frame could not be used; then ``reason`` says why and the
        numbers are NaN.
    reason : str
        Empty when valid.
    tip_angle_rad : float
        Tangent angle at the free end, rad, from +y counter-clockwise (model.md),
        unwrapped (a robot curled past 180 deg reports more than pi).
    tip_x_mm, tip_y_mm : float
        Tip position relative to the clamp exit, mm (x right, y up).
    confidence : float
        0..1: contrast x consistency of the cross-section widths x quality of the tip
        fit x agreement with the expected length (halved after a tie-break).
    length_mm : float
        Visible centreline length from the clamp exit to the tip, mm.
    centreline_mm : ndarray, shape (k, 2)
        Ordered centreline points (x, y), mm, from the clamp exit to the tip (as far as
        the march got when invalid; empty if it never started).
    """

    valid: bool
    reason: str
    tip_angle_rad: float = math.nan
    tip_x_mm: float = math.nan
    tip_y_mm: float = math.nan
    confidence: float = 0.0
    length_mm: float = math.nan
    centreline_mm: NDArray[np.float64] = field(
        default_factory=_empty_centreline, compare=False, repr=False
    )


def _invalid(reason: str, centreline_mm: NDArray[np.float64] | None = None) -> TipResult:
    return TipResult(
        False,
        reason,
        centreline_mm=_empty_centreline() if centreline_mm is None else centreline_mm,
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


def _sample(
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


def _runs(profile: list[float], level: float) -> list[tuple[float, float, bool]]:
    """Runs of ``profile > level``.

    Each run is (left, right) sub-sample crossings, and whether the run touches an end. A
    plain scan over a short Python list (a cross-section has ~70 samples), cheaper
    than a dozen numpy calls.
    """
    out = []
    last = len(profile) - 1
    start = -1
    for i, p in enumerate(profile):
        if p > level:
            if start < 0:
                start = i
        elif start >= 0:
            out.append((start, i - 1))
            start = -1
    if start >= 0:
        out.append((start, last))
    runs = []
    for a, b in out:
        if a > 0:
            p0, p1 = profile[a - 1], profile[a]
            left = a - 1 + (level - p0) / (p1 - p0)
        else:
            left = 0.0
        if b < last:
            p0, p1 = profile[b], profile[b + 1]
            right = b + (p0 - level) / (p0 - p1)
        else:
            right = float(last)
        runs.append((left, right, a == 0 or b == last))
    return runs


def _centroid(profile: NDArray[np.float32], left: float, right: float, radius: float) -> float:
    """Darkness centroid (sample units, 0.5 px per sample) of the run [left, right] plus a margin.

    The window is centred on the run's crossings and reaches 2 px beyond the nominal
    edges, so the centroid uses the whole anti-aliased or blurred edge on both sides.
    """
    mid = 0.5 * (left + right)
    half = 2.0 * (radius + 2.0)  # samples
    lo = max(0, int(math.floor(mid - half)))
    hi = min(profile.size, int(math.ceil(mid + half)) + 1)
    wgt = profile[lo:hi]
    total = float(wgt.sum())
    if total <= 0.5:
        return mid
    return float((wgt * np.arange(lo, hi)).sum() / total)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _refine(
    dark: NDArray[np.float32],
    coarse: NDArray[np.float64],
    radius: float,
    ref: float,
    spacing: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Dense sub-pixel centreline from the coarse one, in one vectorized pass.

    The coarse polyline (px, clamp exit first, tip last) is resampled every ``spacing``
    px; at each sample the darkness across the robot (three rows, 0.5 px steps, out to
    2 px beyond the edges) gives the centroid, and the point moves along the normal onto
    it. Returns the points (clamp exit, refined samples, tip), shape (k, 2) px, and
    their nominal arc lengths (px) along the coarse polyline.
    """
    seg = np.hypot(*np.diff(coarse, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-9])
    coarse = coarse[keep]
    d = np.diff(coarse, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    chord = np.unwrap(np.arctan2(-d[:, 0], -d[:, 1]))
    mid = 0.5 * (cum[:-1] + cum[1:])
    s_d = np.arange(spacing, cum[-1] - 0.5 * spacing, spacing)
    if s_d.size == 0:
        return coarse[[0, -1]], cum[[0, -1]]
    cu = np.interp(s_d, cum, coarse[:, 0])
    cv = np.interp(s_d, cum, coarse[:, 1])
    th = np.interp(s_d, mid, chord)
    du, dv = -np.sin(th), -np.cos(th)
    nu, nv = np.cos(th), -np.sin(th)
    half = radius + 2.0
    offs = np.arange(-half, half + 1e-9, 0.5)
    rows = np.array([-1.0, 0.0, 1.0])
    uu = (
        cu[:, None, None]
        + rows[None, :, None] * du[:, None, None]
        + offs[None, None, :] * nu[:, None, None]
    )
    vv = (
        cv[:, None, None]
        + rows[None, :, None] * dv[:, None, None]
        + offs[None, None, :] * nv[:, None, None]
    )
    n, m = s_d.size, offs.size
    prof = _sample(dark, uu.reshape(n * 3, m), vv.reshape(n * 3, m)).reshape(n, 3, m).mean(axis=1)
    total = prof.sum(axis=1)  # raw darkness: a linear, phase-unbiased centroid
    off = np.where(total > 0.5, (prof * offs).sum(axis=1) / np.maximum(total, 1e-12), 0.0)
    pts = np.stack([cu + off * nu, cv + off * nv], axis=-1)
    out = np.vstack([coarse[:1], pts, coarse[-1:]])
    return out, np.concatenate([[0.0], s_d, [cum[-1]]])


def _fit_tip_angle(
    xy: NDArray[np.float64], s_nom: NDArray[np.float64], window: float, chord: float
) -> NDArray[np.float64]:
    """Angle near the tip as a polynomial in arc length (rad, unwrapped from 0 at the clamp).

    Chords between centreline points ``chord`` mm apart (in nominal arc length) have,
    on a circular arc, exactly the tangent angle of their midpoint; their angles over the
    last ``window`` mm are fitted with a quadratic in ``s - s_tip`` (mm). Returns its
    coefficients, highest power first (the last one is the tip angle).
    """
    n = xy.shape[0]
    ds = float(np.median(np.diff(s_nom))) if n > 2 else 1.0
    lag = max(1, int(round(chord / ds)))
    lag = min(lag, max(1, (n - 1) // 2))
    d = xy[lag:] - xy[:-lag]
    ang = np.arctan2(-d[:, 0], d[:, 1])
    # unwrap along the centreline from 0 at the clamp (consecutive steps, then the lagged chords)
    step = np.diff(xy, axis=0)
    ok = np.hypot(step[:, 0], step[:, 1]) > 1e-12
    cont = np.unwrap(np.concatenate([[0.0], np.arctan2(-step[ok, 0], step[ok, 1])]))
    s_step = 0.5 * (s_nom[:-1] + s_nom[1:])[ok]
    mid = 0.5 * (s_nom[lag:] + s_nom[:-lag])
    near = np.interp(mid, s_step, cont[1:]) if s_step.size else np.zeros_like(mid)
    ang = near + (ang - near + np.pi) % (2.0 * np.pi) - np.pi
    s_tip = float(s_nom[-1])
    sel = mid >= s_tip - window
    if sel.sum() < 3:
        sel = np.zeros_like(sel)
        sel[-min(3, sel.size) :] = True
    x = mid[sel] - s_tip
    y = ang[sel]
    deg = 2 if x.size >= 4 else (1 if x.size >= 2 else 0)
    if deg == 0:
        return np.array([0.0, 0.0, float(y[-1])])
    coef, *_ = np.linalg.lstsq(np.vander(x, deg + 1), y, rcond=None)
    return np.concatenate([np.zeros(2 - deg), coef])


DELTA_DEGREE = 3
"""Degree of the polynomial offset of the band from the reference curve in the tip fit."""

MAX_PIXEL_CORRECTION = math.radians(5.0)
"""Largest accepted change of the tip angle by the pixel fit over the centreline estimate, rad."""

BAND_MARGIN_PX = 2.0
"""Half-width of the band used by the tip fit beyond the robot's radius, px."""

TAPER_PX = 6.0
"""Length (px) of the smooth ends of the tip-fit window."""


def _smooth_step(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """0 below 0, 1 above 1, sin^2 in between (continuous slope: the pixel sums stay accurate)."""
    return np.sin(0.5 * np.pi * np.clip(x, 0.0, 1.0)) ** 2


def _pixel_tangent(
    dark: NDArray[np.float32],
    tip: NDArray[np.float64],
    theta_poly: NDArray[np.float64],
    radius: float,
    window: float,
) -> tuple[float, float, float]:
    """Tip tangent angle (rad, image frame) from all pixels of the last ``window`` px.

    ``theta_poly`` (quadratic, highest power first, in px of arc length from the tip,
    negative toward the clamp) is the first estimate of the angle near the tip; it
    defines a smooth reference curve ending at ``tip``. Every pixel near it gets
    curvilinear coordinates: q, the distance back along the reference to its foot point,
    and delta, its signed offset along the reference's normal. The band's offset from
    the reference is then a small smooth function, fitted as a cubic
    ``delta(q) = a0 + a1 q + a2 q^2 + a3 q^3`` by weighted least squares over
    ``0 < q < window``. Weights are the raw darkness (neither thresholded nor clipped:
    the weighted centre of a box-sampled band is then exact whatever the pixel phase,
    and zero-mean noise cancels) times soft ends (4 px ramps in q); weights and bounds
    depend on q alone, so each cut across the band is weighted symmetrically. Two
    passes, the second on the band around the first fit. The tip tangent follows from
    ``a1``.

    Returns the angle (unwrapped near the first estimate), the correction (rad) and the
    weighted rms spread of the pixels about the fit (px; about 0.58 radius for a clean
    band of uniform darkness). A failed fit returns the first estimate and inf.
    """
    theta0 = float(theta_poly[-1])
    h, w = dark.shape
    reach = window + radius + 4.0
    q_ref = np.arange(0.0, reach + 0.5, 0.5)
    th_ref = np.polyval(theta_poly, -q_ref)
    bu, bv = np.sin(th_ref), np.cos(th_ref)  # unit tangent pointing back toward the clamp
    nu, nv = np.cos(th_ref), -np.sin(th_ref)
    step_u = 0.5 * (bu[1:] + bu[:-1]) * 0.5
    step_v = 0.5 * (bv[1:] + bv[:-1]) * 0.5
    ref_u = tip[0] + np.concatenate([[0.0], np.cumsum(step_u)])
    ref_v = tip[1] + np.concatenate([[0.0], np.cumsum(step_v)])
    pad = radius + 4.0
    u_lo = max(0, int(math.floor(ref_u.min() - pad)))
    u_hi = min(w, int(math.ceil(ref_u.max() + pad)) + 1)
    v_lo = max(0, int(math.floor(ref_v.min() - pad)))
    v_hi = min(h, int(math.ceil(ref_v.max() + pad)) + 1)
    if u_lo >= u_hi or v_lo >= v_hi:
        return theta0, 0.0, math.inf
    # candidate pixels: a fat rasterized band around the reference (geometry only, so the
    # selection does not depend on the grey levels)
    mask = np.zeros((v_hi - v_lo, u_hi - u_lo), np.uint8)
    poly = np.stack([ref_u - u_lo, ref_v - v_lo], axis=-1)
    cv2.polylines(
        mask,
        [np.round(poly * 16.0).astype(np.int32).reshape(-1, 1, 2)],
        False,
        1,
        int(2.0 * (radius + BAND_MARGIN_PX + 2.5)),
        cv2.LINE_8,
        4,
    )
    iv, iu = np.nonzero(mask)
    iv += v_lo
    iu += u_lo
    pu = iu.astype(np.float64)
    pv = iv.astype(np.float64)
    # foot points on the reference: projection on the tip tangent, then two Newton steps
    q = np.clip((pu - tip[0]) * bu[0] + (pv - tip[1]) * bv[0], 0.0, reach)
    for _ in range(2):
        eu = pu - np.interp(q, q_ref, ref_u)
        ev = pv - np.interp(q, q_ref, ref_v)
        q = np.clip(q + eu * np.interp(q, q_ref, bu) + ev * np.interp(q, q_ref, bv), 0.0, reach)
    eu = pu - np.interp(q, q_ref, ref_u)
    ev = pv - np.interp(q, q_ref, ref_v)
    delta = eu * np.interp(q, q_ref, nu) + ev * np.interp(q, q_ref, nv)
    taper = min(TAPER_PX, 0.5 * window)
    wgt = dark[iv, iu].astype(np.float64)
    wgt *= _smooth_step(q / taper) * _smooth_step((window - q) / taper)
    in_window = (q > 0.0) & (q < window)
    half = radius + BAND_MARGIN_PX
    ncoef = DELTA_DEGREE + 1
    scale = window ** np.arange(DELTA_DEGREE, -1, -1, dtype=np.float64)
    coef = np.zeros(ncoef)
    for _ in range(2):
        band = in_window & (np.abs(delta - np.polyval(coef, q)) <= half)
        qs, ds, ws = q[band], delta[band], wgt[band]
        if qs.size < 12 or ws.sum() <= 0.0:
            return theta0, 0.0, math.inf
        a = np.vander(qs / window, ncoef)
        try:
            sol = np.linalg.solve(a.T @ (ws[:, None] * a), a.T @ (ws * ds))
        except np.linalg.LinAlgError:
            return theta0, 0.0, math.inf
        coef = sol / scale
    resid = ds - np.polyval(coef, qs)
    rms = float(np.sqrt(max(0.0, np.sum(ws * resid**2) / np.sum(ws))))
    a1 = float(coef[-2])
    # back tangent of the band's centre at the tip: b0 + a1 n0; outward: the opposite
    tu, tv = -(bu[0] + a1 * nu[0]), -(bv[0] + a1 * nv[0])
    angle = theta0 + _wrap(math.atan2(-tu, -tv) - theta0)
    return angle, angle - theta0, rms


# ------------------------------------------------------------------------ tracker
def _check_geometry(spec: object) -> None:
    missing = [name for name in _GEOMETRY_FIELDS if not hasattr(spec, name)]
    if missing:
        raise TrackerOptionsError(
            f"spec must describe the camera (a CameraSpec); missing: {', '.join(missing)}"
        )


def measure_tip(
    image: object,
    spec: CameraGeometry,
    *,
    previous_tip_angle_rad: float | None = None,
    options: TrackerOptions = TrackerOptions(),
) -> TipResult:
    """Measure the tip angle and position of the robot in one frame.

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W) or (H, W, 3|4)
        The camera frame (mono8; BGR/BGRA is converted). Anything else gives an invalid
        result with the reason, never an exception.
    spec : CameraGeometry
        The camera (a :class:`~amscr_ros.rig.camera.CameraSpec`): size, scale, base
        pixel, robot width, clamp block.
    previous_tip_angle_rad : float, optional
        The last valid tip angle, rad; only used to break a tie between two equally
        plausible continuations of the centreline.
    options : TrackerOptions
        Tuning (defaults for the default camera and the 25 mm robot).

    Returns
    -------
    TipResult
        Valid with the unwrapped tip angle (rad), tip position (mm), confidence and
        centreline; or invalid with the reason (empty/dark frame, no robot at the clamp
        exit, robot leaving the frame, ambiguous centreline, wrong visible length...).

    Raises
    ------
    TrackerOptionsError
        Only if ``spec`` lacks camera fields or ``options`` is not a TrackerOptions
        (configuration errors, not frame errors).
    """
    _check_geometry(spec)
    if not isinstance(options, TrackerOptions):
        raise TrackerOptionsError(
            f"options must be a TrackerOptions, got {type(options).__name__}"
        )
    width, height = int(spec.width_px), int(spec.height_px)
    gray, why = _as_mono(image, (height, width))
    if gray is None:
        return _invalid(why)

    s = float(spec.px_per_mm)
    w_px = float(spec.robot_width_mm) * s
    r_px = 0.5 * w_px
    dark, bg_level = _darkness(gray, w_px)
    if bg_level < 16.0:
        return _invalid(f"image too dark: background {bg_level:.0f} grey levels (no backlight?)")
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
    h = options.step_mm * s
    half_win = options.max_width_ratio * w_px + 2.0
    offs = np.arange(-half_win, half_win + 1e-9, 0.5)
    centre_idx = (offs.size - 1) / 2.0
    rows32 = np.array([[-1.0], [0.0], [1.0]], dtype=np.float32)
    offs32 = offs.astype(np.float32)[None, :]
    max_turn = math.radians(options.max_turn_deg)
    max_len_px = (
        (1.5 * options.expected_length_mm * s)
        if options.expected_length_mm
        else 2.0 * (width + height)
    )
    border = r_px + 1.0
    clamp_half = 0.5 * float(spec.clamp_block_width_mm) * s + r_px
    clamp_u_lo, clamp_u_hi = start_u - clamp_half, start_u + clamp_half

    pts_u = [start_u]
    pts_v = [start_v]
    widths: list[float] = []
    peaks: list[float] = []
    theta = 0.0  # angle of the last chord (rad), starts along the clamp
    kappa = 0.0  # curvature estimate, rad/px
    s_px = 0.0
    ref = math.nan  # robot darkness (median of cross-section peaks)
    tie_broken = False

    def partial() -> NDArray[np.float64]:
        uu, vv = np.asarray(pts_u), np.asarray(pts_v)
        return np.stack([(uu - u0) / s, (v0 - vv) / s], axis=-1)  # mm (distorted if any)

    while True:
        th_pred = theta + kappa * h
        du, dv = -math.sin(th_pred), -math.cos(th_pred)
        nu, nv = math.cos(th_pred), -math.sin(th_pred)
        cu, cv = pts_u[-1] + h * du, pts_v[-1] + h * dv
        if not (border <= cu <= width - 1 - border and border <= cv <= height - 1 - border):
            if not peaks:
                return _invalid(
                    "no robot at the clamp exit (the base pixel is at the image border)"
                )
            # is there still robot at the predicted point? then it runs out of the frame
            probe = _sample(
                dark,
                np.array([[min(max(cu, 0.0), width - 1.0)]]),
                np.array([[min(max(cv, 0.0), height - 1.0)]]),
            )
            if float(probe[0, 0]) > 0.5 * ref:
                return _invalid(f"robot leaves the frame at s = {s_px / s:.1f} mm", partial())
        if s_px > 2.0 * w_px and clamp_u_lo <= cu <= clamp_u_hi and cv >= start_v - 0.5:
            return _invalid(
                f"robot runs into the clamp region at s = {s_px / s:.1f} mm", partial()
            )
        prof3 = cv2.remap(
            dark,
            rows32 * du + offs32 * nu + cu,
            rows32 * dv + offs32 * nv + cv,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0.0,
        )
        profile = prof3.sum(axis=0) * np.float32(1.0 / 3.0)
        plist = profile.tolist()
        peak = max(plist)
        if not peaks:
            peak0 = peak
            if peak0 < options.min_contrast:
                return _invalid(
                    "no robot at the clamp exit "
                    f"(darkness {peak0:.2f} < min_contrast {options.min_contrast:g})"
                )
            ref = peak0
        if peak < max(0.5 * options.min_contrast, 0.3 * ref):
            break  # the robot has faded out: its end
        # half of the local peak: the robot may be fainter here (glare, uneven light)
        level = 0.5 * peak
        runs = _runs(plist, level)
        # candidates: runs wide enough to be the robot, nearest to the predicted centre first
        cands = sorted(
            (
                (abs(0.5 * (a + b) - centre_idx) * 0.5, a, b, t)
                for a, b, t in runs
                if (b - a) * 0.5 >= 0.5 * w_px
            ),
            key=lambda c: c[0],
        )
        near = [c for c in cands if c[0] <= 1.5 * w_px]
        if len(near) > 1 and near[1][0] - near[0][0] < 0.5 * w_px:
            # two separate dark runs equally close to the predicted path: a fork
            if previous_tip_angle_rad is None or not math.isfinite(previous_tip_angle_rad):
                return _invalid(
                    f"centreline ambiguous at s = {s_px / s:.1f} mm: two branches", partial()
                )
            best = None
            for cand in near[:2]:
                off = (0.5 * (cand[1] + cand[2]) - centre_idx) * 0.5
                qu, qv = cu + off * nu, cv + off * nv
                th2 = theta + _wrap(math.atan2(-(qu - pts_u[-1]), -(qv - pts_v[-1])) - theta)
                score = abs(th2 - previous_tip_angle_rad)
                if best is None or score < best[0]:
                    best = (score, cand)
            assert best is not None
            chosen = best[1]
            tie_broken = True
        elif near and near[0][0] <= 0.8 * w_px:
            chosen = near[0]
        else:
            break  # nothing dark on the predicted path: the robot ends here
        _, a, b, touches = chosen
        width_px = (b - a) * 0.5
        if touches or width_px > options.max_width_ratio * w_px:
            return _invalid(
                f"centreline ambiguous at s = {s_px / s:.1f} mm: "
                f"cross-section {width_px / s:.2f} mm wide "
                "(robot touches itself or a dark object)",
                partial(),
            )
        off = _centroid(profile, a, b, r_px) * 0.5 - half_win
        qu, qv = cu + off * nu, cv + off * nv
        ddu, ddv = qu - pts_u[-1], qv - pts_v[-1]
        step = math.hypot(ddu, ddv)
        th_new = theta + _wrap(math.atan2(-ddu, -ddv) - theta)
        if abs(th_new - theta) > max_turn:
            return _invalid(
                f"centreline ambiguous at s = {s_px / s:.1f} mm: "
                f"turns {math.degrees(th_new - theta):.0f} deg in one step",
                partial(),
            )
        kappa = (th_new - theta) / step if len(pts_u) > 1 else 0.0
        theta = th_new
        pts_u.append(qu)
        pts_v.append(qv)
        s_px += step
        widths.append(width_px)
        peaks.append(peak)
        if len(peaks) <= 4 or len(peaks) % 8 == 0:
            ref = float(np.median(peaks))
        if s_px > max_len_px:
            return _invalid(f"centreline does not end within {max_len_px / s:.0f} mm", partial())

    if not peaks:
        return _invalid("no robot at the clamp exit")

    # ---- the free end: half-level crossing along the extrapolated centreline
    level = 0.5 * float(np.mean(peaks[-2:]))
    th_end = theta + 0.5 * kappa * h
    a_grid = np.arange(0.0, h + 2.0 * w_px + 2.0, 0.25)
    th_a = th_end + kappa * a_grid
    steps_u = -np.sin(th_a) * 0.25
    steps_v = -np.cos(th_a) * 0.25
    lu = pts_u[-1] + np.concatenate([[0.0], np.cumsum(steps_u[:-1])])
    lv = pts_v[-1] + np.concatenate([[0.0], np.cumsum(steps_v[:-1])])
    nu_a, nv_a = np.cos(th_a), -np.sin(th_a)
    lat = np.array([-0.5, 0.0, 0.5])[:, None]
    along = _sample(dark, lu + lat * nu_a, lv + lat * nv_a).mean(axis=0)
    below = np.flatnonzero(along < level)
    inside = (lu >= 0) & (lu <= width - 1) & (lv >= 0) & (lv <= height - 1)
    if below.size == 0 or not inside[: below[0] + 1].all():
        return _invalid(f"robot leaves the frame at s = {s_px / s:.1f} mm", partial())
    i = int(below[0])
    if i == 0:
        a_edge = 0.0
    else:
        p0, p1 = float(along[i - 1]), float(along[i])
        a_edge = a_grid[i - 1] + 0.25 * (p0 - level) / (p0 - p1)
    cap = r_px if options.tip_cap == "round" else 0.0
    a_tip = a_edge - cap
    # tip point on the extrapolated arc (short: straight-line step is enough to 0.01 px)
    th_tip_dir = th_end + kappa * 0.5 * a_tip
    tip_u = pts_u[-1] - math.sin(th_tip_dir) * a_tip
    tip_v = pts_v[-1] - math.cos(th_tip_dir) * a_tip

    # ---- coarse centreline: clamp exit, march centres (those before the tip), tip
    coarse = np.stack([np.asarray(pts_u), np.asarray(pts_v)], axis=-1)
    if a_tip < 0.0:  # the last centres lie in the cap, beyond the end of the centreline
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(coarse, axis=0).T))])
        coarse = coarse[cum <= cum[-1] + a_tip]
    coarse = np.vstack([coarse, [[tip_u, tip_v]]])
    refined, s_nom = _refine(dark, coarse, r_px, ref, options.refine_spacing_mm * s)

    # ---- tip tangent in the image: chord estimate, then a fit to the pixels of the tip end
    xy_img = np.stack([(refined[:, 0] - u0) / s, (v0 - refined[:, 1]) / s], axis=-1)
    theta_poly = _fit_tip_angle(xy_img, s_nom / s, options.fit_window_mm, options.chord_mm)
    theta_poly_px = theta_poly / np.array([s * s, s, 1.0])  # same polynomial, arc length in px
    tip_angle, correction, rms_px = _pixel_tangent(
        dark, refined[-1], theta_poly_px, r_px, options.fit_window_mm * s
    )
    fit_ok = math.isfinite(rms_px) and abs(correction) <= MAX_PIXEL_CORRECTION
    if (
        not fit_ok
    ):  # the pixel fit failed or disagrees with the centreline: keep the chord estimate
        tip_angle = float(theta_poly[-1])

    # ---- to the world frame (mm), undistorted
    uv = refined
    if options.distortion is not None:
        dtip = np.array([-math.sin(tip_angle), -math.cos(tip_angle)])
        both = undistort_pixels(np.vstack([uv, uv[-1:] + dtip]), k_mat, options.distortion)
        uv, ahead = both[:-1], both[-1]
        du_t, dv_t = ahead - uv[-1]
        tip_angle = tip_angle + _wrap(math.atan2(-du_t, -dv_t) - tip_angle)
        uv[0] = (u0, v0)  # the clamp exit is defined in the ideal image
    xy = np.stack([(uv[:, 0] - u0) / s, (v0 - uv[:, 1]) / s], axis=-1)  # mm
    length_mm = float(np.hypot(*np.diff(xy, axis=0).T).sum())
    rms = rms_px / max(r_px, 1e-9)  # residual of the pixel fit, in robot half-widths
    if options.expected_length_mm is not None:
        dl = length_mm - options.expected_length_mm
        if abs(dl) > options.length_tolerance_mm:
            return _invalid(
                f"visible length {length_mm:.1f} mm differs "
                f"from the expected {options.expected_length_mm:g} mm "
                f"by more than {options.length_tolerance_mm:g} mm (tip occluded or out of view?)",
                xy,
            )
        length_q = 1.0 - 0.5 * abs(dl) / options.length_tolerance_mm
    else:
        length_q = 1.0
    widths_arr = np.asarray(widths)
    width_q = float(np.mean(np.abs(widths_arr / w_px - 1.0) < 0.3))
    contrast_q = min(1.0, ref / 0.5)
    fit_q = math.exp(-max(0.0, rms - 0.6) / 0.2) if fit_ok else 0.3
    confidence = contrast_q * width_q * fit_q * length_q * (0.5 if tie_broken else 1.0)
    return TipResult(
        valid=True,
        reason="",
        tip_angle_rad=tip_angle,
        tip_x_mm=float(xy[-1, 0]),
        tip_y_mm=float(xy[-1, 1]),
        confidence=float(min(max(confidence, 0.0), 1.0)),
        length_mm=length_mm,
        centreline_mm=xy,
    )
