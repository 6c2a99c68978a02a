"""Tip measurement: the tip angle and position of the robot from one top-view frame.

The frame geometry is the one of :mod:`amscr_ros.rig.camera` (model.md conventions):
``u = u0 + s * x_mm``, ``v = v0 - s * y_mm`` with ``s = px_per_mm`` and the clamp exit at
the base pixel ``(u0, v0)``; an image direction (du, dv) has the model angle
``atan2(-du, -dv)``. The robot is dark on a light background (a backlit top view) and
leaves the clamp at the base pixel along +y (up in the image).

:func:`measure_tip` is a thin driver over stages, each a function in its own module
that returns a small result or an :class:`~amscr_ros.vision.result.Invalid` with the
reason the frame cannot be measured (scipy's ``solve_ivp`` over its solver steps is the
model). In order (:class:`Stages`, swappable one by one with :func:`dataclasses.replace`):

0. :func:`~amscr_ros.vision.frame.prepare_frame`: input checks, flat-field darkness map,
   clamp removed;
1. :func:`~amscr_ros.vision.march.march_centreline`: coarse centreline from the clamp
   exit, unwrapped angle, refusals where it is ambiguous;
2. :func:`~amscr_ros.vision.end.find_end`: the free end (round or flat cap);
3. :func:`~amscr_ros.vision.refine.refine_centreline`: dense sub-pixel centreline;
4. :func:`~amscr_ros.vision.tangent.tip_tangent`: tip tangent from the chords and the
   pixels of the tip end;
5. :func:`~amscr_ros.vision.world.to_world`: undistortion and conversion to mm;
6. :func:`~amscr_ros.vision.confidence.assess`: the length check and the confidence.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from amscr_ros.vision.confidence import assess
from amscr_ros.vision.end import find_end
from amscr_ros.vision.errors import TrackerOptionsError
from amscr_ros.vision.frame import CameraGeometry, check_geometry, prepare_frame
from amscr_ros.vision.march import march_centreline
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.refine import refine_centreline
from amscr_ros.vision.result import Invalid, TipResult
from amscr_ros.vision.tangent import tip_tangent
from amscr_ros.vision.world import to_world

__all__ = [
    "DEFAULT_OPTIONS",
    "DEFAULT_STAGES",
    "CameraGeometry",
    "Stages",
    "TipResult",
    "TrackerOptions",
    "measure_tip",
]


@dataclass(frozen=True)
class Stages:
    """The stage functions :func:`measure_tip` runs, in order (see the module docstring).

    Replace one to try another implementation of that stage, e.g.
    ``dataclasses.replace(DEFAULT_STAGES, end=my_find_end)``; each must keep its
    signature and return its result type or an :class:`Invalid`.
    """

    prepare: Callable[..., Any] = prepare_frame
    march: Callable[..., Any] = march_centreline
    end: Callable[..., Any] = find_end
    refine: Callable[..., Any] = refine_centreline
    tangent: Callable[..., Any] = tip_tangent
    to_world: Callable[..., Any] = to_world
    confidence: Callable[..., Any] = assess


DEFAULT_STAGES = Stages()
"""The shipped stages."""

DEFAULT_OPTIONS = TrackerOptions()
"""The default tracker options."""


def measure_tip(
    image: object,
    spec: CameraGeometry,
    *,
    previous_tip_angle_rad: float | None = None,
    options: TrackerOptions = DEFAULT_OPTIONS,
    stages: Stages = DEFAULT_STAGES,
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
    stages : Stages
        The stage functions (default :data:`DEFAULT_STAGES`).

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
    check_geometry(spec)
    if not isinstance(options, TrackerOptions):
        raise TrackerOptionsError(
            f"options must be a TrackerOptions, got {type(options).__name__}"
        )
    frame = stages.prepare(image, spec, options)
    if isinstance(frame, Invalid):
        return frame.result()
    march = stages.march(frame, options, previous_tip_angle_rad=previous_tip_angle_rad)
    if isinstance(march, Invalid):
        return march.result()
    end = stages.end(frame, march, options)
    if isinstance(end, Invalid):
        return end.result()
    centreline = stages.refine(frame, march, end, options)
    tangent = stages.tangent(frame, centreline, options)
    world = stages.to_world(frame, centreline, tangent, options)
    confidence = stages.confidence(frame, march, tangent, world, options)
    if isinstance(confidence, Invalid):
        return confidence.result()
    xy = world.centreline_mm
    return TipResult(
        valid=True,
        reason="",
        tip_angle_rad=world.tip_angle_rad,
        tip_x_mm=float(xy[-1, 0]),
        tip_y_mm=float(xy[-1, 1]),
        confidence=confidence,
        length_mm=world.length_mm,
        centreline_mm=xy,
    )
