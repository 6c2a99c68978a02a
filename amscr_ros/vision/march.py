"""Stage 1 of the tracker: the coarse centreline, marched from the clamp exit.

Start angle 0: clamped along +y. Each step predicts the next centre ``step_mm`` ahead,
extrapolating the curvature, samples the darkness across the robot there (bilinear,
three rows averaged), finds the dark runs at half the local peak, takes the one nearest
the prediction and moves the point to its darkness centroid. The direction is carried
from step to step, so the angle accumulates continuously: a robot curled to 200 deg
gives 200 deg, not -160 deg. The march stops where the robot fades or narrows (the
round cap), and refuses the frame (:class:`~amscr_ros.vision.result.Invalid`) where it
leaves the frame, runs into the clamp, widens (the robot touches itself or a dark
object), splits (two branches) or turns implausibly.

``previous_tip_angle_rad`` is only a tie-breaker: when two separate dark runs across the
robot are equally close to the predicted path, the one that moves the angle toward the
previous tip angle is taken (and the confidence is halved later); without it such a
frame is invalid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from amscr_ros.vision.frame import Frame, sample
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.result import Invalid
from amscr_ros.vision.section import SAMPLE_PX, derivative, template

__all__ = ["March", "march_centreline", "wrap"]

MIN_START_LEVEL = 0.5
"""Least foreground across the robot at the first step (the exit is ~1 by construction)."""

FADE_LEVEL = 0.3
"""The robot ends where the foreground across it falls below this fraction of its level."""

FADE_NOISE = 4.0
"""... or below this many noise deviations."""

MIN_STRENGTH = 0.4
"""Least edge strength (width template) of a section, relative to the robot's."""

TOUCH_LEVEL = 0.5
"""Foreground beside both edges above this fraction of the robot's: something touches it."""


@dataclass(frozen=True)
class March:
    """The coarse centreline found by :func:`march_centreline`.

    Parameters
    ----------
    points : ndarray, shape (k, 2)
        Centres (u, v), px, from the clamp exit (as seen in the image) to the last one.
    widths : ndarray, shape (k - 1,)
        Width of the chosen dark run at each step, px.
    peaks : ndarray, shape (k - 1,)
        Peak darkness across the robot at each step.
    theta : float
        Image angle of the last chord, rad (unwrapped from the clamp's direction).
    kappa : float
        Curvature estimate at the last step, rad/px.
    step_px : float
        Marching step, px.
    length_px : float
        Arc length marched, px.
    ref : float
        Darkness of the robot (median of the cross-section peaks).
    tie_broken : bool
        Whether the previous tip angle had to choose between two branches.
    """

    points: NDArray[np.float64]
    widths: NDArray[np.float64]
    peaks: NDArray[np.float64]
    theta: float
    kappa: float
    step_px: float
    length_px: float
    ref: float
    tie_broken: bool


@dataclass(frozen=True)
class _Geometry:
    """Constants of one march (derived from the frame and the options)."""

    step: float
    half_win: float
    centre_idx: float
    rows32: NDArray[np.float32]
    offs32: NDArray[np.float32]
    max_turn: float
    max_len_px: float
    border: float
    clamp_half: float

    @classmethod
    def of(cls, frame: Frame, options: TrackerOptions) -> _Geometry:
        s, w_px = frame.px_per_mm, frame.robot_width_px
        half_win = max(options.max_width_ratio, 1.5) * w_px + 4.0
        offs = np.arange(-half_win, half_win + 1e-9, SAMPLE_PX)
        clamp_half = 0.5 * frame.clamp_block_width_mm * s + frame.radius_px
        return cls(
            step=options.step_mm * s,
            half_win=half_win,
            centre_idx=(offs.size - 1) / 2.0,
            rows32=np.array([[-1.0], [0.0], [1.0]], dtype=np.float32),
            offs32=offs.astype(np.float32)[None, :],
            max_turn=math.radians(options.max_turn_deg),
            max_len_px=(
                (1.5 * options.expected_length_mm * s)
                if options.expected_length_mm
                else 2.0 * (frame.width + frame.height)
            ),
            border=frame.radius_px + 1.0,
            clamp_half=clamp_half,
        )


def march_centreline(
    frame: Frame, options: TrackerOptions, *, previous_tip_angle_rad: float | None = None
) -> March | Invalid:
    """March the coarse centreline from the clamp exit to the robot's end (module docstring).

    Parameters
    ----------
    frame : Frame
        The prepared frame.
    options : TrackerOptions
        ``step_mm``, ``max_width_ratio``, ``max_turn_deg`` and ``expected_length_mm``
        (the march gives up at 1.5 times it).
    previous_tip_angle_rad : float, optional
        Tie-breaker between two equally plausible branches, rad.

    Returns
    -------
    March or Invalid
        The centres, or why the frame cannot be measured (with the partial centreline).
    """
    g = _Geometry.of(frame, options)
    s, w_px, h = frame.px_per_mm, frame.robot_width_px, g.step
    pts_u = [frame.start_u]
    pts_v = [frame.start_v]
    widths: list[float] = []
    peaks: list[float] = []
    strengths: list[float] = []
    theta = frame.start_angle  # image angle of the last chord (rad), starts along the clamp
    kappa = 0.0  # curvature estimate, rad/px
    s_px = 0.0
    ref = math.nan  # the robot's foreground level (median of the sections' plateaus)
    s_ref = math.nan  # the edges' strength (median of the sections' templates)
    tie_broken = False

    def failed(reason: str) -> Invalid:
        return Invalid(reason, frame.to_mm(np.asarray(pts_u), np.asarray(pts_v)))

    while True:
        th_pred = theta + kappa * h
        du, dv = -math.sin(th_pred), -math.cos(th_pred)
        nu, nv = math.cos(th_pred), -math.sin(th_pred)
        cu, cv = pts_u[-1] + h * du, pts_v[-1] + h * dv
        where = _outside(frame, g, cu, cv, started=bool(peaks), ref=ref)
        if where == "border":
            return Invalid("no robot at the clamp exit (the base pixel is at the image border)")
        if where == "leaves":
            return failed(f"robot leaves the frame at s = {s_px / s:.1f} mm")
        if s_px > 2.0 * w_px:
            x_loc, y_loc = frame.local(cu, cv)
            if abs(x_loc) <= g.clamp_half and y_loc <= 0.5:
                return failed(f"robot runs into the clamp region at s = {s_px / s:.1f} mm")
        profile = _cross_section(frame.fg, g, cu, cv, du, dv, nu, nv)
        sec = _Section(profile, w_px)
        if not peaks:
            first = sec.strongest_near(g.centre_idx, 0.5 * w_px / SAMPLE_PX)
            if first is None or sec.plateau(first) < MIN_START_LEVEL:
                level = 0.0 if first is None else sec.plateau(first)
                return Invalid(
                    f"no robot at the clamp exit (foreground {level:.2f} < {MIN_START_LEVEL:g})"
                )
            ref, s_ref = sec.plateau(first), sec.s[first]
        pick = _pick(sec, g, w_px, ref, s_ref, previous_tip_angle_rad)
        if pick is None:
            break  # nothing like the robot on the predicted path: it ends here
        if isinstance(pick, str):
            return failed(f"centreline ambiguous at s = {s_px / s:.1f} mm: {pick}")
        candidates, fork = pick
        if fork:
            chosen = _break_tie(
                candidates, g, cu, cv, nu, nv, pts_u[-1], pts_v[-1], theta, previous_tip_angle_rad
            )
            tie_broken = True
        else:
            chosen = candidates[0]
        left, right, strength = sec.edges(chosen)
        plateau = sec.plateau(chosen)
        if plateau < max(FADE_LEVEL * ref, FADE_NOISE * frame.noise):
            break  # the robot has faded out: its end
        width_px = (right - left) * SAMPLE_PX
        beside = sec.beside(left, right, w_px)
        if min(beside) > TOUCH_LEVEL * plateau:
            return failed(
                f"centreline ambiguous at s = {s_px / s:.1f} mm: "
                f"the foreground continues on both sides of the robot "
                "(robot touches itself or another object)"
            )
        off = 0.5 * (left + right) * SAMPLE_PX - g.half_win
        qu, qv = cu + off * nu, cv + off * nv
        ddu, ddv = qu - pts_u[-1], qv - pts_v[-1]
        step = math.hypot(ddu, ddv)
        th_new = theta + wrap(math.atan2(-ddu, -ddv) - theta)
        if abs(th_new - theta) > g.max_turn:
            return failed(
                f"centreline ambiguous at s = {s_px / s:.1f} mm: "
                f"turns {math.degrees(th_new - theta):.0f} deg in one step"
            )
        if s_px > 3.0 * w_px and _meets_itself(pts_u, pts_v, qu, qv, w_px, h):
            return failed(
                f"centreline ambiguous at s = {s_px / s:.1f} mm: the robot touches itself"
            )
        kappa = (th_new - theta) / step if len(pts_u) > 1 else 0.0
        theta = th_new
        pts_u.append(qu)
        pts_v.append(qv)
        s_px += step
        widths.append(width_px)
        peaks.append(plateau)
        strengths.append(strength)
        if len(peaks) <= 4 or len(peaks) % 8 == 0:
            ref = float(np.median(peaks))
            s_ref = float(np.median(strengths))
        if s_px > g.max_len_px:
            return failed(f"centreline does not end within {g.max_len_px / s:.0f} mm")

    if not peaks:
        return Invalid("no robot at the clamp exit")
    return March(
        points=np.stack([np.asarray(pts_u), np.asarray(pts_v)], axis=-1),
        widths=np.asarray(widths),
        peaks=np.asarray(peaks),
        theta=theta,
        kappa=kappa,
        step_px=h,
        length_px=s_px,
        ref=ref,
        tie_broken=tie_broken,
    )


# ---------------------------------------------------------------------- kernels
def _outside(
    frame: Frame, g: _Geometry, cu: float, cv: float, *, started: bool, ref: float
) -> str:
    """Where the predicted centre lies: "" inside, "border" at the first step, "leaves" later.

    Beyond the frame's border after the first step, the robot leaves the frame only if
    the predicted point is still dark; otherwise the march goes on (and ends there).
    """
    width, height, border = frame.width, frame.height, g.border
    if border <= cu <= width - 1 - border and border <= cv <= height - 1 - border:
        return ""
    if not started:
        return "border"
    # is there still robot at the predicted point? then it runs out of the frame
    probe = sample(
        frame.fg,
        np.array([[min(max(cu, 0.0), width - 1.0)]]),
        np.array([[min(max(cv, 0.0), height - 1.0)]]),
    )
    return "leaves" if float(probe[0, 0]) > 0.5 * ref else ""


def _cross_section(
    fg: NDArray[np.float32],
    g: _Geometry,
    cu: float,
    cv: float,
    du: float,
    dv: float,
    nu: float,
    nv: float,
) -> NDArray[np.float32]:
    """Darkness across the robot at (cu, cv): three rows along (du, dv) averaged, 0.5 px steps."""
    prof3 = cv2.remap(
        fg,
        g.rows32 * du + g.offs32 * nu + cu,
        g.rows32 * dv + g.offs32 * nv + cv,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    return prof3.sum(axis=0) * np.float32(1.0 / 3.0)


_Run = int  # a candidate: the sample index of a template peak in the section


class _Section:
    """One cross-section: foreground, its derivative and the width template.

    Held as Python lists: a section has ~70 samples, where a scan in Python is cheaper
    than a dozen numpy calls (the march makes one section per step).
    """

    __slots__ = ("d", "hw", "p", "reach", "s", "w_px")

    def __init__(self, profile: NDArray[np.float32], w_px: float) -> None:
        d = derivative(profile[None, :], w_px)
        self.p: list[float] = profile.tolist()
        self.d: list[float] = d[0].tolist()
        self.s: list[float] = template(d, w_px)[0].tolist()
        self.w_px = w_px
        self.hw = 0.5 * w_px / SAMPLE_PX
        self.reach = max(2, int(math.ceil(w_px / 3.0 / SAMPLE_PX)))

    def strongest_near(self, centre: float, reach: float) -> int | None:
        lo, hi = max(0, int(centre - reach)), min(len(self.s), int(centre + reach) + 1)
        if lo >= hi:
            return None
        i = max(range(lo, hi), key=self.s.__getitem__)
        return i if self.s[i] > 0.0 else None

    def peaks(self, level: float) -> list[int]:
        s = self.s
        return [
            i
            for i in range(1, len(s) - 1)
            if s[i] > level and s[i] >= s[i - 1] and s[i] > s[i + 1]
        ]

    def plateau(self, i: int) -> float:
        """Mean foreground over the middle third of the robot centred at sample ``i``."""
        half = max(1, int(self.w_px / 6.0 / SAMPLE_PX))
        seg = self.p[max(0, i - half) : i + half + 1]
        return sum(seg) / len(seg)

    def edges(self, i: int) -> tuple[float, float, float]:
        """Left and right edges (samples) near ``i -+ w/2`` and their summed slopes."""
        d, m = self.d, len(self.d)

        def extreme(target: float, sign: float) -> tuple[float, float]:
            c = int(round(target))
            lo, hi = max(1, c - self.reach), min(m - 2, c + self.reach)
            if lo > hi:
                return target, 0.0
            j = max(range(lo, hi + 1), key=lambda k: sign * d[k])
            y0, y1, y2 = sign * d[j - 1], sign * d[j], sign * d[j + 1]
            den = y0 - 2.0 * y1 + y2
            off = 0.5 * (y0 - y2) / den if abs(den) > 1e-12 else 0.0
            return j + min(0.5, max(-0.5, off)), y1

        left, dl = extreme(i - self.hw, 1.0)
        right, dr = extreme(i + self.hw, -1.0)
        return left, right, dl + dr

    def beside(self, left: float, right: float, w_px: float) -> tuple[float, float]:
        """Foreground just outside both edges (a third of a width, at least 2 px, out)."""
        gap = max(2.0, w_px / 3.0) / SAMPLE_PX
        m = len(self.p) - 1
        lo, hi = int(round(left - gap)), int(round(right + gap))
        return (self.p[lo] if lo >= 0 else 0.0, self.p[hi] if hi <= m else 0.0)


def _pick(
    sec: _Section,
    g: _Geometry,
    w_px: float,
    ref: float,
    s_ref: float,
    previous_tip_angle_rad: float | None,
) -> tuple[list[_Run], bool] | str | None:
    """The template peaks that may continue the robot, nearest first, and whether they fork.

    A candidate is a peak of the width template above :data:`MIN_STRENGTH` of the
    robot's edge strength with a plateau above :data:`FADE_LEVEL` of its level. Returns
    None where none lies near the predicted path (the robot ends), a reason (str) for an
    unresolvable fork, or (candidates, fork).
    """
    peaks = sec.peaks(MIN_STRENGTH * s_ref)
    cands = sorted(
        (
            (abs(i - g.centre_idx) * SAMPLE_PX, int(i))
            for i in peaks
            if sec.plateau(int(i)) >= FADE_LEVEL * ref
        ),
        key=lambda c: c[0],
    )
    near = [c for c in cands if c[0] <= 1.5 * w_px]
    if (
        len(near) > 1
        and near[1][0] - near[0][0] < 0.5 * w_px
        and abs(near[1][1] - near[0][1]) * SAMPLE_PX >= w_px
    ):
        # two separate robots equally close to the predicted path: a fork
        if previous_tip_angle_rad is None or not math.isfinite(previous_tip_angle_rad):
            return "two branches"
        return [c[1] for c in near[:2]], True
    if near and near[0][0] <= 0.8 * w_px:
        return [near[0][1]], False
    return None


def _meets_itself(
    pts_u: list[float], pts_v: list[float], qu: float, qv: float, w_px: float, step: float
) -> bool:
    """Whether (qu, qv) comes within a robot width of the centreline more than 3 widths back."""
    back = int(math.ceil(3.0 * w_px / max(step, 1e-9))) + 1
    if len(pts_u) <= back:
        return False
    du = np.asarray(pts_u[:-back]) - qu
    dv = np.asarray(pts_v[:-back]) - qv
    return bool(np.min(du * du + dv * dv) < w_px * w_px)


def _break_tie(
    candidates: list[_Run],
    g: _Geometry,
    cu: float,
    cv: float,
    nu: float,
    nv: float,
    last_u: float,
    last_v: float,
    theta: float,
    previous_tip_angle_rad: float | None,
) -> _Run:
    """Of two forking runs, the one that turns the centreline toward the previous tip angle."""
    assert previous_tip_angle_rad is not None
    best: tuple[float, _Run] | None = None
    for cand in candidates:
        off = (cand - g.centre_idx) * SAMPLE_PX
        qu, qv = cu + off * nu, cv + off * nv
        th2 = theta + wrap(math.atan2(-(qu - last_u), -(qv - last_v)) - theta)
        score = abs(th2 - previous_tip_angle_rad)
        if best is None or score < best[0]:
            best = (score, cand)
    assert best is not None
    return best[1]


def wrap(a: float) -> float:
    """The angle ``a`` (rad) wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
