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

__all__ = ["March", "march_centreline", "wrap"]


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
        Angle of the last chord, rad (image directions, unwrapped from 0 at the clamp).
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
    clamp_u_lo: float
    clamp_u_hi: float

    @classmethod
    def of(cls, frame: Frame, options: TrackerOptions) -> _Geometry:
        s, w_px = frame.px_per_mm, frame.robot_width_px
        half_win = options.max_width_ratio * w_px + 2.0
        offs = np.arange(-half_win, half_win + 1e-9, 0.5)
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
            clamp_u_lo=frame.start_u - clamp_half,
            clamp_u_hi=frame.start_u + clamp_half,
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
        ``step_mm``, ``min_contrast``, ``max_width_ratio``, ``max_turn_deg`` and
        ``expected_length_mm`` (the march gives up at 1.5 times it).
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
    theta = 0.0  # angle of the last chord (rad), starts along the clamp
    kappa = 0.0  # curvature estimate, rad/px
    s_px = 0.0
    ref = math.nan  # robot darkness (median of cross-section peaks)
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
        if s_px > 2.0 * w_px and g.clamp_u_lo <= cu <= g.clamp_u_hi and cv >= frame.start_v - 0.5:
            return failed(f"robot runs into the clamp region at s = {s_px / s:.1f} mm")
        profile = _cross_section(frame.dark, g, cu, cv, du, dv, nu, nv)
        plist = profile.tolist()
        peak = max(plist)
        if not peaks:
            if peak < options.min_contrast:
                return Invalid(
                    "no robot at the clamp exit "
                    f"(darkness {peak:.2f} < min_contrast {options.min_contrast:g})"
                )
            ref = peak
        if peak < max(0.5 * options.min_contrast, 0.3 * ref):
            break  # the robot has faded out: its end
        pick = _pick_run(plist, peak, g, w_px, previous_tip_angle_rad)
        if pick is None:
            break  # nothing dark on the predicted path: the robot ends here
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
        _, a, b, touches = chosen
        width_px = (b - a) * 0.5
        if touches or width_px > options.max_width_ratio * w_px:
            return failed(
                f"centreline ambiguous at s = {s_px / s:.1f} mm: "
                f"cross-section {width_px / s:.2f} mm wide "
                "(robot touches itself or a dark object)"
            )
        off = _centroid(profile, a, b, frame.radius_px) * 0.5 - g.half_win
        qu, qv = cu + off * nu, cv + off * nv
        ddu, ddv = qu - pts_u[-1], qv - pts_v[-1]
        step = math.hypot(ddu, ddv)
        th_new = theta + wrap(math.atan2(-ddu, -ddv) - theta)
        if abs(th_new - theta) > g.max_turn:
            return failed(
                f"centreline ambiguous at s = {s_px / s:.1f} mm: "
                f"turns {math.degrees(th_new - theta):.0f} deg in one step"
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
        frame.dark,
        np.array([[min(max(cu, 0.0), width - 1.0)]]),
        np.array([[min(max(cv, 0.0), height - 1.0)]]),
    )
    return "leaves" if float(probe[0, 0]) > 0.5 * ref else ""


def _cross_section(
    dark: NDArray[np.float32],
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
        dark,
        g.rows32 * du + g.offs32 * nu + cu,
        g.rows32 * dv + g.offs32 * nv + cv,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    return prof3.sum(axis=0) * np.float32(1.0 / 3.0)


_Run = tuple[float, float, float, bool]  # (distance from the prediction px, left, right, touches)


def _pick_run(
    plist: list[float],
    peak: float,
    g: _Geometry,
    w_px: float,
    previous_tip_angle_rad: float | None,
) -> tuple[list[_Run], bool] | str | None:
    """The dark runs that may continue the robot, nearest first, and whether they fork.

    Returns None where nothing dark lies on the predicted path (the robot ends), a reason
    (str) for an unresolvable fork, or (candidates, fork).
    """
    # half of the local peak: the robot may be fainter here (glare, uneven light)
    runs = _runs(plist, 0.5 * peak)
    # candidates: runs wide enough to be the robot, nearest to the predicted centre first
    cands = sorted(
        (
            (abs(0.5 * (a + b) - g.centre_idx) * 0.5, a, b, t)
            for a, b, t in runs
            if (b - a) * 0.5 >= 0.5 * w_px
        ),
        key=lambda c: c[0],
    )
    near = [c for c in cands if c[0] <= 1.5 * w_px]
    if len(near) > 1 and near[1][0] - near[0][0] < 0.5 * w_px:
        # two separate dark runs equally close to the predicted path: a fork
        if previous_tip_angle_rad is None or not math.isfinite(previous_tip_angle_rad):
            return "two branches"
        return near[:2], True
    if near and near[0][0] <= 0.8 * w_px:
        return near[:1], False
    return None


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
        off = (0.5 * (cand[1] + cand[2]) - g.centre_idx) * 0.5
        qu, qv = cu + off * nu, cv + off * nv
        th2 = theta + wrap(math.atan2(-(qu - last_u), -(qv - last_v)) - theta)
        score = abs(th2 - previous_tip_angle_rad)
        if best is None or score < best[0]:
            best = (score, cand)
    assert best is not None
    return best[1]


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


def wrap(a: float) -> float:
    """The angle ``a`` (rad) wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
