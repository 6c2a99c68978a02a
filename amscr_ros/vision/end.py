"""Stage 2 of the tracker: the free end of the robot, and its shape.

Past the last centre of the march, the foreground is sampled along the extrapolated
centreline and along four parallel lines (at 0.3 and 0.6 of the robot's half width on
either side). On each line the end of the outline is where the foreground first falls
below :data:`END_LEVEL` of the robot's level, refined by the area of the step there
(the level beyond it may be a shadow, not the sheet). The five end points tell the end's shape:

- a round end (a half disc beyond the centreline's end): ``a(l) = c + sqrt(r^2 - l^2)``;
- a cut end (flat, or oblique by hand): ``a(l) = c + m l`` (m: the cut's slope).

``TrackerOptions.tip_cap`` chooses the model (``"round"``, ``"flat"``: a cut with m = 0,
``"cut"``: any slope), or ``"auto"`` the one that fits the end points best (where the
robot is too thin to tell, the one whose length agrees with ``expected_length_mm``). The
tip, the end of the centreline, is at ``c`` along the extrapolated centreline; march
centres beyond it (inside a round cap) are dropped, so the coarse centreline ends there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.frame import Frame, sample
from amscr_ros.vision.march import March
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.result import Invalid

__all__ = ["End", "find_end"]

END_SAMPLE_PX = 0.25
"""Spacing of the samples along the extrapolated centreline, px."""

LINES = (-0.6, -0.3, 0.0, 0.3, 0.6)
"""Lateral offsets of the end's sample lines, in half widths of the robot."""

END_LEVEL = 0.7
"""The outline ends where the foreground first falls below this fraction of the robot's
(a shadow beyond the end is darker than the sheet but not as dark as the robot)."""

END_WINDOW_PX = 3.0
"""Half-width of the window whose area places the end's step, px."""

THIN_RADIUS_PX = 2.5
"""Below this half width (px) the end points cannot tell a round end from a cut one."""


@dataclass(frozen=True)
class End:
    """The free end found by :func:`find_end`.

    Parameters
    ----------
    tip : ndarray, shape (2,)
        The tip (end of the centreline), (u, v) px as seen in the image.
    coarse : ndarray, shape (k, 2)
        The coarse centreline, px: clamp exit, the march centres before the tip, the tip.
    shape : {"round", "flat", "cut"}
        The end's shape model used.
    slope : float
        The cut's slope ``m`` (0 for round and flat ends): ``tan`` of its angle from square.
    residual_px : float
        Rms distance of the end points from the model, px.
    """

    tip: NDArray[np.float64]
    coarse: NDArray[np.float64]
    shape: Literal["round", "flat", "cut"] = "round"
    slope: float = 0.0
    residual_px: float = 0.0


def find_end(frame: Frame, march: March, options: TrackerOptions) -> End | Invalid:
    """Find the robot's free end beyond the march, and its shape (module docstring).

    Parameters
    ----------
    frame : Frame
        The prepared frame.
    march : March
        The coarse centreline.
    options : TrackerOptions
        ``tip_cap`` and ``expected_length_mm``.

    Returns
    -------
    End or Invalid
        Invalid when the foreground never falls off inside the frame (the robot leaves it).
    """
    h, w_px, s, r = march.step_px, frame.robot_width_px, frame.px_per_mm, frame.radius_px
    theta, kappa = march.theta, march.kappa
    last_u, last_v = march.points[-1]
    level = END_LEVEL * float(np.mean(march.peaks[-2:]))
    th_end = theta + 0.5 * kappa * h
    # the lines start a step back (the last centre may already lie on the end's face)
    back = min(h, march.length_px)
    a = np.arange(-back, h + 2.0 * w_px + 4.0, END_SAMPLE_PX)
    th_a = th_end + kappa * np.maximum(a, 0.0)
    lu = last_u + np.concatenate([[0.0], np.cumsum(-np.sin(th_a[:-1]) * END_SAMPLE_PX)])
    lv = last_v + np.concatenate([[0.0], np.cumsum(-np.cos(th_a[:-1]) * END_SAMPLE_PX)])
    lu += math.sin(th_a[0]) * back
    lv += math.cos(th_a[0]) * back
    nu_a, nv_a = np.cos(th_a), -np.sin(th_a)
    lat = np.asarray(LINES)[:, None] * r
    along = sample(frame.fg, lu + lat * nu_a, lv + lat * nv_a)  # (5, n)
    centre_line = along[len(LINES) // 2]
    below = np.flatnonzero(centre_line < level)
    inside = (lu >= 0) & (lu <= frame.width - 1) & (lv >= 0) & (lv <= frame.height - 1)
    partial = frame.to_mm(march.points[:, 0], march.points[:, 1])
    if below.size == 0 or not inside[: below[0] + 1].all():
        return Invalid(f"robot leaves the frame at s = {march.length_px / s:.1f} mm", partial)
    ends = np.array([_end_on_line(row, level) for row in along]) - back
    fits = _fit_end(ends, lat[:, 0], r)
    shape, c, slope, resid = _choose(fits, options, march, frame)
    a_tip = c
    # tip point on the extrapolated arc (short: straight-line step is enough to 0.01 px)
    th_tip_dir = th_end + kappa * 0.5 * a_tip
    tip_u = last_u - math.sin(th_tip_dir) * a_tip
    tip_v = last_v - math.cos(th_tip_dir) * a_tip
    coarse = march.points
    if a_tip < 0.0:  # the last centres lie in the cap, beyond the end of the centreline
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(coarse, axis=0).T))])
        coarse = coarse[cum <= cum[-1] + a_tip]
    tip = np.array([tip_u, tip_v])
    return End(
        tip=tip,
        coarse=np.vstack([coarse, tip[None, :]]),
        shape=shape,
        slope=slope,
        residual_px=resid,
    )


# ---------------------------------------------------------------------- kernels
def _end_on_line(row: NDArray[np.float32], level: float) -> float:
    """Where the outline ends on one line (px from its start), or NaN.

    The first fall below ``level``, refined by the area of the step within
    :data:`END_WINDOW_PX` of it between the level before (the robot) and after (the
    sheet or a shadow); the crossing itself if the step is too small to say.
    """
    below = np.flatnonzero(row < level)
    if below.size == 0:
        return math.nan
    i = int(below[0])
    if i == 0:
        return 0.0
    p0, p1 = float(row[i - 1]), float(row[i])
    cross = (i - 1) + (p0 - level) / (p0 - p1) if p0 != p1 else float(i)
    half = int(round(END_WINDOW_PX / END_SAMPLE_PX))
    lo, hi = int(round(cross)) - half, int(round(cross)) + half
    if lo < 0 or hi >= row.size:
        return cross * END_SAMPLE_PX
    seg = row[lo : hi + 1].astype(np.float64)
    before, after = 0.5 * (seg[0] + seg[1]), 0.5 * (seg[-1] + seg[-2])
    step = before - after
    if step < 0.25 * level:
        return cross * END_SAMPLE_PX
    area = seg[1:-1].sum() + 0.5 * (seg[0] + seg[-1])
    width = float(hi - lo)
    x = (area - after * width) / step  # a sharp fall at x has this area
    if not 0.0 <= x <= width:
        return cross * END_SAMPLE_PX
    return (lo + x) * END_SAMPLE_PX


@dataclass(frozen=True)
class _Fit:
    c: float
    slope: float
    resid: float


def _fit_end(ends: NDArray[np.float64], lat: NDArray[np.float64], r: float) -> dict[str, _Fit]:
    """Fit the end models to the end points ``ends`` (px along) at lateral offsets ``lat``."""
    ok = np.isfinite(ends)
    e, l_ = ends[ok], lat[ok]
    out: dict[str, _Fit] = {}
    if e.size == 0:
        return out
    cap = np.sqrt(np.maximum(r * r - l_ * l_, 0.0))
    c = float(np.mean(e - cap))
    out["round"] = _Fit(c, 0.0, float(np.sqrt(np.mean((e - cap - c) ** 2))))
    c0 = float(np.mean(e))
    out["flat"] = _Fit(c0, 0.0, float(np.sqrt(np.mean((e - c0) ** 2))))
    if e.size >= 3:
        m, c1 = np.polyfit(l_, e, 1)
        out["cut"] = _Fit(float(c1), float(m), float(np.sqrt(np.mean((e - c1 - m * l_) ** 2))))
    else:
        out["cut"] = out["flat"]
    return out


def _choose(
    fits: dict[str, _Fit], options: TrackerOptions, march: March, frame: Frame
) -> tuple[Literal["round", "flat", "cut"], float, float, float]:
    """The end model: the one asked for, or the best for ``tip_cap="auto"``."""
    if not fits:
        return "round", 0.0, 0.0, math.inf
    want = options.tip_cap
    if want in ("round", "flat", "cut"):
        f = fits[want]
        return want, f.c, f.slope, f.resid
    if frame.radius_px >= THIN_RADIUS_PX:
        name = min(("round", "cut"), key=lambda k: fits[k].resid)
        if name == "cut" and abs(fits["cut"].slope) < 0.1:
            name = "flat" if fits["flat"].resid <= 1.5 * fits["cut"].resid else "cut"
    elif options.expected_length_mm is not None:
        # too thin to see the shape: the one whose length agrees with the robot's
        target = options.expected_length_mm * frame.px_per_mm - march.length_px
        name = min(("round", "flat"), key=lambda k: abs(fits[k].c - target))
    else:
        name = "round"
    f = fits[name]
    return name, f.c, f.slope, f.resid  # type: ignore[return-value]
