"""Stage 6 of the tracker: sanity and confidence.

The visible length must match ``expected_length_mm`` within ``length_tolerance_mm`` (an
occluded or cut-off tip is refused instead of reported). The confidence, 0..1, is a
logistic map of features of the image evidence (:func:`features`: the robot's contrast
and signal-to-noise ratio, the consistency of the cross-section widths, the quality of
the tip fit and how far it had to correct the chord estimate, the agreement with the
expected length, the robot's width in pixels, the curvature at the tip, how even the
robot's level is along it and how smoothly the centreline turns, a tie-break; and the
two that catch a steady bias of the edges: how far the centreline is from a smooth
elastica-like curve and the tip tangent from that curve's end
(:func:`smooth_shape_residual`), and how differently the sheet looks on the robot's two
sides (:func:`side_asymmetry`)). Its coefficients (:data:`COEFFICIENTS`) were fitted on
rendered lab frames whose truth is known, to the event "the tip angle is within 1 deg"
(``python -m amscr_ros.bench.tracker --fit-confidence``, on training seeds the
benchmark does not use): the confidence is meant as the chance of 1 deg given that
evidence. It is halved when the march had to break a tie with the previous frame's tip
angle. A frame whose confidence is below :data:`MIN_CONFIDENCE` is refused as
unreliable (its evidence says it is most likely wrong), not reported; the reason names
the evidence that weighed most (:func:`weakest_evidence`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.frame import Frame, sample
from amscr_ros.vision.march import March
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.result import Invalid
from amscr_ros.vision.tangent import Tangent
from amscr_ros.vision.world import World

__all__ = [
    "COEFFICIENTS",
    "EVIDENCE",
    "FEATURES",
    "MIN_CONFIDENCE",
    "REFERENCE",
    "assess",
    "features",
    "length_check",
    "logistic",
    "side_asymmetry",
    "smooth_shape_residual",
    "weakest_evidence",
]

FEATURES = (
    "log_contrast",
    "log_snr",
    "width_fraction",
    "width_spread",
    "fit_rms",
    "fit_failed",
    "correction_deg",
    "length_error",
    "tie_broken",
    "log_width_px",
    "tip_curvature",
    "level_spread",
    "wiggle",
    "shape_residual",
    "tip_disagreement",
    "side_asymmetry",
    "tip_side_asymmetry",
)
"""The names of :func:`features`, in order."""

SHAPE_ORDER = 4
"""Order of the polynomial tangent angle along the arc the centreline is compared with."""

# fitted by `python -m amscr_ros.bench.tracker --fit-confidence` (see the module docstring):
# 2424 frames of seeds 101 and 102, 90.5 % of them within 1 deg; on them, 96.6 % of the
# frames at >= 0.8 (the benchmark's threshold) are within 1 deg and 95.4 % of those within
# 1 deg reach 0.8; of the 76 frames below 0.3, 92.1 % were more than 1 deg off (76.3 %
# more than 2 deg)
COEFFICIENTS: tuple[float, ...] = (
    -2.0010,  # intercept
    -0.2374,  # log_contrast
    0.5958,  # log_snr
    -0.0234,  # width_fraction
    -0.2774,  # width_spread
    -0.1766,  # fit_rms
    -0.0055,  # fit_failed
    -0.1684,  # correction_deg
    -3.3902,  # length_error
    -0.1129,  # tie_broken
    1.3124,  # log_width_px
    -1.3865,  # tip_curvature
    -0.0661,  # level_spread
    -0.2917,  # wiggle
    -0.1339,  # shape_residual
    -0.6992,  # tip_disagreement
    -1.5618,  # side_asymmetry
    -1.3233,  # tip_side_asymmetry
)
"""Intercept, then one weight per :data:`FEATURES` entry."""

REFERENCE: tuple[float, ...] = (
    -0.0513,  # log_contrast
    5.8051,  # log_snr
    1.0000,  # width_fraction
    0.0031,  # width_spread
    0.0027,  # fit_rms
    0.0000,  # fit_failed
    0.1540,  # correction_deg
    0.0045,  # length_error
    0.0000,  # tie_broken
    2.3026,  # log_width_px
    0.0309,  # tip_curvature
    0.0019,  # level_spread
    0.0102,  # wiggle
    0.5248,  # shape_residual
    0.0778,  # tip_disagreement
    0.0016,  # side_asymmetry
    0.0021,  # tip_side_asymmetry
)
"""The median features of the training frames within 1 deg (same fit): a refusal names
the feature that pulls the confidence down most from there."""

EVIDENCE = {
    "log_contrast": "contrast",
    "log_snr": "weak robot against the noise",
    "width_fraction": "uneven width",
    "width_spread": "uneven width",
    "fit_rms": "ragged tip edges",
    "fit_failed": "tip fit failed",
    "correction_deg": "tip fit far from the chords",
    "length_error": "visible length off",
    "tie_broken": "tie-break",
    "log_width_px": "thin robot",
    "tip_curvature": "tight curl at the tip",
    "level_spread": "uneven level along the robot",
    "wiggle": "ragged centreline",
    "shape_residual": "centreline not a smooth curve",
    "tip_disagreement": "tip tangent turned away from the robot's shape",
    "side_asymmetry": "one side differs (shadow, highlight or line along an edge)",
    "tip_side_asymmetry": "one side of the tip differs (shadow, highlight or cut)",
}
"""What each feature says when it is the main reason for a refusal."""

MIN_CONFIDENCE = 0.3
"""A valid frame below this confidence is refused as unreliable."""


def weakest_evidence(
    x: NDArray[np.float64], coefficients: tuple[float, ...] = COEFFICIENTS
) -> str:
    """The feature of ``x`` that lowers the logistic's argument most from :data:`REFERENCE`."""
    pull = np.asarray(coefficients[1:]) * (np.asarray(x) - np.asarray(REFERENCE))
    return FEATURES[int(np.argmin(pull))]


def features(
    frame: Frame, march: March, tangent: Tangent, world: World, options: TrackerOptions
) -> NDArray[np.float64]:
    """The confidence's features of one measurement (:data:`FEATURES`), shape (17,).

    All are cheap summaries of what the earlier stages found: nothing here knows the
    truth.
    """
    w = max(frame.robot_width_px, 1e-9)
    rms = tangent.rms_px / max(frame.radius_px, 1e-9) if tangent.fit_ok else 5.0
    widths = march.widths / w if march.widths.size else np.ones(1)
    if options.expected_length_mm is not None and options.length_tolerance_mm > 0:
        dl = abs(world.length_mm - options.expected_length_mm) / options.length_tolerance_mm
    else:
        dl = 0.0
    peaks = march.peaks if march.peaks.size else np.ones(1)
    pts = march.points
    if len(pts) >= 4:
        d = np.diff(pts, axis=0)
        ang = np.unwrap(np.arctan2(-d[:, 0], -d[:, 1]))
        wiggle = float(np.sqrt(np.mean(np.diff(ang, 2) ** 2))) if ang.size >= 3 else 0.0
    else:
        wiggle = 0.0
    residual, disagreement = smooth_shape_residual(world)
    side, tip_side = side_asymmetry(frame, march, options)
    return np.array(
        [
            math.log(max(frame.contrast, 1e-3)),
            math.log(1.0 / max(frame.noise, 1e-4)),
            float(np.mean(np.abs(widths - 1.0) < 0.3)),
            min(float(np.median(np.abs(widths - 1.0))), 2.0),
            min(float(rms), 5.0),
            0.0 if tangent.fit_ok else 1.0,
            min(abs(math.degrees(tangent.correction)), 10.0)
            if math.isfinite(tangent.correction)
            else 10.0,
            min(float(dl), 1.0),
            1.0 if march.tie_broken else 0.0,
            math.log(w),
            min(abs(march.kappa) * w, 2.0),
            min(float(np.std(peaks) / max(abs(march.ref), 1e-9)), 2.0),
            min(wiggle, 2.0),
            min(residual, 5.0),
            min(disagreement, 10.0),
            min(side, 2.0),
            min(tip_side, 2.0),
        ]
    )


def smooth_shape_residual(world: World) -> tuple[float, float]:
    """How far the measured centreline is from a smooth elastica-like curve.

    The robot's tangent angle is a smooth function of its arc length (an elastica in a
    uniform field): the centreline's chord angles are fitted by a polynomial of order
    :data:`SHAPE_ORDER` in the arc length (least squares, weighted by the chords'
    lengths). Returns the rms residual of the chord angles about it (deg) and how far
    the tip tangent measured over the fit window is from the smooth curve's angle at
    the tip (deg): a steady bias of the edges near the tip (an oblique cut, a shadow, a
    blur) turns the tip tangent away from the rest of the robot's shape.
    """
    xy = world.centreline_mm
    if xy.shape[0] < SHAPE_ORDER + 3 or not math.isfinite(world.tip_angle_rad):
        return 0.0, 0.0
    d = np.diff(xy, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    keep = seg > 1e-9
    d, seg = d[keep], seg[keep]
    if seg.size < SHAPE_ORDER + 2:
        return 0.0, 0.0
    ang = np.unwrap(np.arctan2(-d[:, 0], d[:, 1]))
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(cum[-1])
    u = (0.5 * (cum[:-1] + cum[1:])) / length  # 0..1 along the robot
    basis = np.vander(u, SHAPE_ORDER + 1)
    wts = np.sqrt(seg / seg.mean())
    coef, *_ = np.linalg.lstsq(basis * wts[:, None], ang * wts, rcond=None)
    res = ang - basis @ coef
    rms = math.degrees(float(np.sqrt(np.average(res**2, weights=seg))))
    tip_smooth = float(np.polyval(coef, 1.0))
    tip = float(world.tip_angle_rad)
    tip += 2.0 * math.pi * round((tip_smooth - tip) / (2.0 * math.pi))
    return rms, abs(math.degrees(tip - tip_smooth))


def side_asymmetry(frame: Frame, march: March, options: TrackerOptions) -> tuple[float, float]:
    """How differently the sheet looks on the robot's two sides, along it and at the tip.

    The foreground just outside each edge (1.5 and 3 px beyond the robot's half-width)
    is sampled along the coarse centreline: a shadow, a highlight or a line along one
    side moves that side's edge, and the centreline with it. Returns the mean absolute
    left-minus-right difference over the robot and over its last ``fit_window_mm``, as
    fractions of the robot's level.
    """
    pts = march.points
    if len(pts) < 3:
        return 0.0, 0.0
    d = np.diff(pts, axis=0)
    n = np.hypot(d[:, 0], d[:, 1])
    ok = n > 1e-9
    if ok.sum() < 2:
        return 0.0, 0.0
    mid = 0.5 * (pts[:-1] + pts[1:])[ok]
    t = d[ok] / n[ok, None]
    normal = np.stack([-t[:, 1], t[:, 0]], axis=-1)
    offs = np.array([frame.radius_px + 1.5, frame.radius_px + 3.0])
    left_u = mid[:, 0, None] + offs[None, :] * normal[:, 0, None]
    left_v = mid[:, 1, None] + offs[None, :] * normal[:, 1, None]
    right_u = mid[:, 0, None] - offs[None, :] * normal[:, 0, None]
    right_v = mid[:, 1, None] - offs[None, :] * normal[:, 1, None]
    left = sample(frame.fg, left_u, left_v).mean(axis=1)
    right = sample(frame.fg, right_u, right_v).mean(axis=1)
    level = max(abs(march.ref), 1e-9)
    diff = np.abs(left - right) / level
    s = np.concatenate([[0.0], np.cumsum(n[ok])])[1:]
    tip = s >= s[-1] - options.fit_window_mm * frame.px_per_mm
    return float(np.mean(diff)), float(np.mean(diff[tip])) if tip.any() else 0.0


def logistic(x: NDArray[np.float64], coefficients: tuple[float, ...] = COEFFICIENTS) -> float:
    """The logistic map of the features ``x`` (0..1)."""
    z = coefficients[0] + float(np.dot(np.asarray(coefficients[1:]), x))
    return 1.0 / (1.0 + math.exp(-min(max(z, -50.0), 50.0)))


def length_check(world: World, options: TrackerOptions) -> Invalid | None:
    """The refusal of a visible length outside the tolerance, or None."""
    if options.expected_length_mm is not None:
        dl = world.length_mm - options.expected_length_mm
        if abs(dl) > options.length_tolerance_mm:
            return Invalid(
                f"visible length {world.length_mm:.1f} mm differs "
                f"from the expected {options.expected_length_mm:g} mm "
                f"by more than {options.length_tolerance_mm:g} mm (tip occluded or out of view?)",
                world.centreline_mm,
            )
    return None


def assess(
    frame: Frame, march: March, tangent: Tangent, world: World, options: TrackerOptions
) -> float | Invalid:
    """The confidence of a measurement (0..1), or why it is refused.

    Parameters
    ----------
    frame : Frame
        The prepared frame.
    march : March
        The coarse centreline (contrast, widths, tie-break).
    tangent : Tangent
        The tip fit (its residual).
    world : World
        The centreline in mm (its length).
    options : TrackerOptions
        ``expected_length_mm`` and ``length_tolerance_mm``.

    Returns
    -------
    float or Invalid
        Invalid for a visible length outside the tolerance, or a confidence below
        :data:`MIN_CONFIDENCE`.
    """
    wrong_length = length_check(world, options)
    if wrong_length is not None:
        return wrong_length
    x = features(frame, march, tangent, world, options)
    confidence = logistic(x)
    if march.tie_broken:  # the previous frame, not this one, chose the branch
        confidence *= 0.5
    if confidence < MIN_CONFIDENCE:
        return Invalid(
            f"unreliable measurement: confidence {confidence:.2f} < {MIN_CONFIDENCE:g} "
            f"(mostly: {EVIDENCE[weakest_evidence(x)]})",
            world.centreline_mm,
        )
    return float(min(max(confidence, 0.0), 1.0))
