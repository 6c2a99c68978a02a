"""What the tracker returns: :class:`TipResult`, and :class:`Invalid`, a stage's refusal.

Every stage of :func:`amscr_ros.vision.tip.measure_tip` returns its own small result or
an :class:`Invalid` with the reason the frame cannot be measured; the driver turns the
first :class:`Invalid` into an invalid :class:`TipResult`. A frame is never an exception.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["Invalid", "TipResult"]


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
        0..1: the fitted chance that the tip angle is within 1 deg, from the image
        evidence (:mod:`amscr_ros.vision.confidence`; halved after a tie-break).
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


@dataclass(frozen=True)
class Invalid:
    """A stage's refusal: the frame cannot be measured, and why.

    Parameters
    ----------
    reason : str
        One line naming what is wrong with the frame.
    centreline_mm : ndarray, shape (k, 2), optional
        How far the centreline got (mm, clamp exit first), for debugging; empty if none.
    """

    reason: str
    centreline_mm: NDArray[np.float64] = field(
        default_factory=_empty_centreline, compare=False, repr=False
    )

    def result(self) -> TipResult:
        """The invalid :class:`TipResult` carrying this reason."""
        return TipResult(False, self.reason, centreline_mm=self.centreline_mm)
