"""Stage 2 of the tracker: the free end of the robot.

Past the last centre of the march, the darkness is sampled along the extrapolated
centreline (three lateral samples, 0.25 px steps); the end of the outline is where it
falls below half the robot's darkness. The tip, the end of the centreline, lies the cap
radius (half the robot width) inside the outline for a round end (``tip_cap="round"``)
and on it for a flat-cut one (``"flat"``). March centres beyond the tip (inside a round
cap) are dropped, so the coarse centreline ends at the tip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.frame import Frame, sample
from amscr_ros.vision.march import March
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.result import Invalid

__all__ = ["End", "find_end"]

END_SAMPLE_PX = 0.25
"""Spacing of the samples along the extrapolated centreline, px."""


@dataclass(frozen=True)
class End:
    """The free end found by :func:`find_end`.

    Parameters
    ----------
    tip : ndarray, shape (2,)
        The tip (end of the centreline), (u, v) px as seen in the image.
    coarse : ndarray, shape (k, 2)
        The coarse centreline, px: clamp exit, the march centres before the tip, the tip.
    """

    tip: NDArray[np.float64]
    coarse: NDArray[np.float64]


def find_end(frame: Frame, march: March, options: TrackerOptions) -> End | Invalid:
    """Find the robot's free end beyond the march (module docstring).

    Parameters
    ----------
    frame : Frame
        The prepared frame.
    march : March
        The coarse centreline.
    options : TrackerOptions
        ``tip_cap``: round or flat end.

    Returns
    -------
    End or Invalid
        Invalid when the darkness never falls off inside the frame (the robot leaves it).
    """
    h, w_px, s = march.step_px, frame.robot_width_px, frame.px_per_mm
    theta, kappa = march.theta, march.kappa
    last_u, last_v = march.points[-1]
    level = 0.5 * float(np.mean(march.peaks[-2:]))
    th_end = theta + 0.5 * kappa * h
    a = np.arange(0.0, h + 2.0 * w_px + 2.0, END_SAMPLE_PX)
    th_a = th_end + kappa * a
    steps_u = -np.sin(th_a) * END_SAMPLE_PX
    steps_v = -np.cos(th_a) * END_SAMPLE_PX
    lu = last_u + np.concatenate([[0.0], np.cumsum(steps_u[:-1])])
    lv = last_v + np.concatenate([[0.0], np.cumsum(steps_v[:-1])])
    nu_a, nv_a = np.cos(th_a), -np.sin(th_a)
    lat = np.array([-0.5, 0.0, 0.5])[:, None]
    along = sample(frame.dark, lu + lat * nu_a, lv + lat * nv_a).mean(axis=0)
    below = np.flatnonzero(along < level)
    inside = (lu >= 0) & (lu <= frame.width - 1) & (lv >= 0) & (lv <= frame.height - 1)
    if below.size == 0 or not inside[: below[0] + 1].all():
        return Invalid(
            f"robot leaves the frame at s = {march.length_px / s:.1f} mm",
            frame.to_mm(march.points[:, 0], march.points[:, 1]),
        )
    i = int(below[0])
    if i == 0:
        a_edge = 0.0
    else:
        p0, p1 = float(along[i - 1]), float(along[i])
        a_edge = a[i - 1] + END_SAMPLE_PX * (p0 - level) / (p0 - p1)
    cap = frame.radius_px if options.tip_cap == "round" else 0.0
    a_tip = a_edge - cap
    # tip point on the extrapolated arc (short: straight-line step is enough to 0.01 px)
    th_tip_dir = th_end + kappa * 0.5 * a_tip
    tip_u = last_u - math.sin(th_tip_dir) * a_tip
    tip_v = last_v - math.cos(th_tip_dir) * a_tip
    coarse = march.points
    if a_tip < 0.0:  # the last centres lie in the cap, beyond the end of the centreline
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(coarse, axis=0).T))])
        coarse = coarse[cum <= cum[-1] + a_tip]
    tip = np.array([tip_u, tip_v])
    return End(tip=tip, coarse=np.vstack([coarse, tip[None, :]]))
