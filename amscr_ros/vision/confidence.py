"""Stage 6 of the tracker: sanity and confidence.

The visible length must match ``expected_length_mm`` within ``length_tolerance_mm`` (an
occluded or cut-off tip is refused instead of reported). The confidence, 0..1, is the
product of the robot's contrast, the consistency of the cross-section widths with the
robot's width, the quality of the tip fit and the agreement with the expected length,
halved after a tie-break.
"""

from __future__ import annotations

import math

import numpy as np

from amscr_ros.vision.frame import Frame
from amscr_ros.vision.march import March
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.result import Invalid
from amscr_ros.vision.tangent import Tangent
from amscr_ros.vision.world import World

__all__ = ["assess"]


def assess(
    frame: Frame, march: March, tangent: Tangent, world: World, options: TrackerOptions
) -> float | Invalid:
    """The confidence of a measurement (0..1), or why it is refused (wrong visible length).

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
    """
    rms = tangent.rms_px / max(frame.radius_px, 1e-9)  # residual, in robot half-widths
    if options.expected_length_mm is not None:
        dl = world.length_mm - options.expected_length_mm
        if abs(dl) > options.length_tolerance_mm:
            return Invalid(
                f"visible length {world.length_mm:.1f} mm differs "
                f"from the expected {options.expected_length_mm:g} mm "
                f"by more than {options.length_tolerance_mm:g} mm (tip occluded or out of view?)",
                world.centreline_mm,
            )
        length_q = 1.0 - 0.5 * abs(dl) / options.length_tolerance_mm
    else:
        length_q = 1.0
    width_q = float(np.mean(np.abs(march.widths / frame.robot_width_px - 1.0) < 0.3))
    contrast_q = min(1.0, frame.contrast / 0.25)
    fit_q = math.exp(-max(0.0, rms - 0.6) / 0.2) if tangent.fit_ok else 0.3
    confidence = contrast_q * width_q * fit_q * length_q * (0.5 if march.tie_broken else 1.0)
    return float(min(max(confidence, 0.0), 1.0))
