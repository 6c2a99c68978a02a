"""The tracker in lab conditions (``amscr bench --only tracker``).

Frames are drawn by the lab renderer (:mod:`amscr_ros.rig.camera_scene`), which knows
nothing of how the tracker measures: it traces every pixel through the camera's pose
and lens to the jig plane and shades what it finds there (sheet, clamp, rod, shadow).
Each *condition* (:data:`CONDITIONS`) is a family of lab set-ups: a few *sessions*,
each a set-up drawn at random within the condition (a roll, a sheet and its position,
a lamp, an end cut by hand...), calibrated the way a lab would calibrate it (one
zero-field frame of the straight robot, :func:`~amscr_ros.vision.calibration.calibrate_zero_field`;
a board on the jig for a tilted camera; the lens' coefficients when there is one), then
frames of the robot in postures drawn from three families:

- ``elastica``: equilibria of the energy model (the conventional robot and the optimal
  linear-pattern one, n = 40, at random field directions and magnitudes up to 30 kA/m);
- ``smooth``: random cubic angle profiles (:func:`~amscr_ros.rig.camera.random_smooth_shape`);
- ``tip_curl``: the angle growing as s^p, p in [2, 4] (the curvature largest at the tip).

Per condition: the error of the tip angle (median, p95, max over the valid frames), the
invalid frames, the valid frames more than :data:`WRONG_DEG` off, the confidence's
separation of frames within 1 deg from the others at :data:`CONFIDENCE_THRESHOLD`, the
calibration's roll and scale errors, and the time per frame (single thread). Timing is
reported here, never asserted in tests.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from amscr_ros.bench.common import BenchInputError, BenchOptions, SectionResult
from amscr_ros.vision.options import TrackerOptions

__all__ = [
    "CONDITIONS",
    "CONFIDENCE_THRESHOLD",
    "Condition",
    "Look",
    "bench_tracker",
    "fit_confidence",
    "run_condition",
    "section_tracker",
]

WRONG_DEG = 2.0
"""A valid frame more than this far off (deg) is counted wrong."""

GOOD_DEG = 1.0
"""The confidence separates frames within this (deg) from the rest."""

CONFIDENCE_THRESHOLD = 0.8
"""The documented threshold: confidence >= this should mean within :data:`GOOD_DEG`."""

SINGLE_TARGETS = {"median": 0.3, "p95": 1.0, "invalid": 2.0, "wrong": 0.5}
COMBINED_TARGETS = {"median": 0.5, "p95": 1.5, "invalid": 100.0, "wrong": 1.0}


@dataclass(frozen=True)
class Look:
    """One session's set-up: the camera, its effects, and how it was calibrated.

    Parameters
    ----------
    camera : CameraSpec
        Size, scale, base pixel, robot width, clamp.
    effects : tuple
        Camera effects (render stage and after), as a scene would list them.
    colour : bool
        BGR frames.
    board : bool
        Calibrate the plane with a board on the jig (a tilted camera).
    """

    camera: Any
    effects: tuple[Any, ...]
    colour: bool = False
    board: bool = False


@dataclass(frozen=True)
class Condition:
    """A family of lab set-ups (see the module docstring)."""

    name: str
    what: str
    draw: Callable[[np.random.Generator], Look]
    families: tuple[str, ...] = ("elastica", "smooth", "tip_curl")
    combined: bool = False


# -------------------------------------------------------------------- conditions
def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _sign(rng: np.random.Generator) -> float:
    return 1.0 if rng.random() < 0.5 else -1.0


def _camera(**kw: Any) -> Any:
    from amscr_ros.rig.camera import CameraSpec

    return CameraSpec(**kw)


def _fx() -> Any:
    import amscr_ros.rig.camera_effects as fx

    return fx


def _sheet(rng: np.random.Generator, kind: str, **kw: Any) -> Any:
    return _fx().Background(
        kind=kind,
        angle_deg=_u(rng, -8.0, 8.0),
        offset_x_mm=_u(rng, 0.0, 10.0),
        offset_y_mm=_u(rng, 0.0, 10.0),
        seed=int(rng.integers(0, 2**31)),
        **kw,
    )


def _front(rng: np.random.Generator, **kw: Any) -> Any:
    args = {
        "mode": "front",
        "elevation_deg": _u(rng, 55.0, 75.0),
        "azimuth_deg": _u(rng, -180.0, 180.0),
        "ambient": _u(rng, 0.4, 0.6),
    }
    args.update(kw)
    return _fx().Lighting(**args)


def _c_backlit(rng: np.random.Generator) -> Look:
    return Look(_camera(), (_fx().Rod(),))


def _c_roll(rng: np.random.Generator) -> Look:
    fx = _fx()
    return Look(_camera(), (fx.CameraPose(roll_deg=_sign(rng) * _u(rng, 0.5, 3.0)), fx.Rod()))


def _c_tilt(rng: np.random.Generator) -> Look:
    fx = _fx()
    pose = fx.CameraPose(
        roll_deg=_u(rng, -2.0, 2.0), tilt_deg=_u(rng, 4.0, 10.0), tilt_axis_deg=_u(rng, 0, 180)
    )
    return Look(_camera(), (pose, fx.Rod()), board=True)


def _c_flat(rng: np.random.Generator) -> Look:
    return Look(_camera(), (_fx().Rod(end="flat"),))


def _c_oblique(rng: np.random.Generator) -> Look:
    return Look(_camera(), (_fx().Rod(end="oblique", cut_deg=_sign(rng) * _u(rng, 10, 35)),))


def _c_paper(rng: np.random.Generator) -> Look:
    return Look(_camera(), (_sheet(rng, "paper"), _front(rng), _fx().Rod()))


def _c_graph_back(rng: np.random.Generator) -> Look:
    return Look(_camera(), (_sheet(rng, "graph_paper"), _fx().Rod()))


def _c_graph_front(rng: np.random.Generator) -> Look:
    return Look(_camera(), (_sheet(rng, "graph_paper"), _front(rng), _fx().Rod()))


def _c_mat(rng: np.random.Generator) -> Look:
    return Look(_camera(), (_sheet(rng, "cutting_mat"), _front(rng), _fx().Rod()), colour=True)


def _c_light_rod(rng: np.random.Generator) -> Look:
    fx = _fx()
    rod = fx.Rod(colour=(0.85, 0.85, 0.85))
    return Look(_camera(), (_sheet(rng, "cloth"), _front(rng), rod))


def _c_low_contrast(rng: np.random.Generator) -> Look:
    return Look(_camera(), (_fx().Rod(transmittance=_u(rng, 0.75, 0.85)),))


def _c_highlights(rng: np.random.Generator) -> Look:
    light = _front(rng, specular=_u(rng, 100.0, 200.0), elevation_deg=_u(rng, 45.0, 65.0))
    return Look(_camera(), (_sheet(rng, "paper"), light, _fx().Rod()))


def _c_shadows(rng: np.random.Generator) -> Look:
    light = _front(rng, elevation_deg=_u(rng, 40.0, 50.0), ambient=_u(rng, 0.25, 0.35))
    return Look(_camera(), (_sheet(rng, "paper"), light, _fx().Rod()))


def _c_noise(rng: np.random.Generator) -> Look:
    return Look(_camera(), (_fx().Rod(), _fx().SensorNoise(_u(rng, 6.0, 10.0))))


def _c_jpeg(rng: np.random.Generator) -> Look:
    fx = _fx()
    return Look(_camera(), (fx.Rod(), fx.SensorNoise(2.0), fx.Jpeg(int(rng.integers(30, 51)))))


def _c_blur(rng: np.random.Generator) -> Look:
    fx = _fx()
    blur = fx.DefocusBlur(_u(rng, 1.5, 3.0))
    motion = fx.MotionBlur(_u(rng, 2.0, 5.0), _u(rng, -180.0, 180.0))
    return Look(_camera(), (fx.Rod(), blur, motion))


def _c_colour(rng: np.random.Generator) -> Look:
    fx = _fx()
    rod = fx.Rod(colour=(0.15, 0.2, 0.75))  # a red rod
    sheet = fx.Background(kind="plain", colour=(0.7, 0.55, 0.3), texture=0.03)  # blue card
    return Look(_camera(), (sheet, _front(rng), rod), colour=True)


def _c_lens(rng: np.random.Generator) -> Look:
    fx = _fx()
    lens = fx.LensDistortion(k1=_u(rng, -0.25, -0.05), k2=_u(rng, 0.0, 0.05))
    return Look(_camera(), (lens, fx.Rod()))


def _c_glare(rng: np.random.Generator) -> Look:
    fx = _fx()
    glare = fx.Glare(_u(rng, -15, 15), _u(rng, 5, 25), _u(rng, 2.0, 6.0), _u(rng, 60, 150))
    return Look(
        _camera(), (fx.Rod(), glare, fx.UnevenLighting(_u(rng, 0.2, 0.8), _u(rng, -180, 180), 0.3))
    )


def _c_thin(rng: np.random.Generator) -> Look:
    return Look(_camera(robot_width_mm=0.25), (_fx().Rod(),))


def _c_res(width: int, height: int, scale: float) -> Callable[[np.random.Generator], Look]:
    def draw(rng: np.random.Generator) -> Look:
        cam = _camera(
            width_px=width,
            height_px=height,
            px_per_mm=scale,
            base_u_px=width / 2.0,
            base_v_px=height * 0.625,
            focal_px=1.25 * width,
        )
        return Look(cam, (_fx().Rod(), _fx().SensorNoise(2.0)))

    return draw


def _c_backlit_lab(rng: np.random.Generator) -> Look:
    """A light table: roll, a hand-cut end, slight defocus, uneven panel, noise, JPEG."""
    fx = _fx()
    effects = (
        fx.CameraPose(roll_deg=_sign(rng) * _u(rng, 0.5, 2.5)),
        fx.Rod(end="oblique", cut_deg=_u(rng, -20, 20)),
        _sheet(rng, "paper", texture=0.02),
        fx.DefocusBlur(_u(rng, 0.5, 1.2)),
        fx.UnevenLighting(_u(rng, 0.1, 0.4), _u(rng, -180, 180), _u(rng, 0.1, 0.3)),
        fx.SensorNoise(_u(rng, 2.0, 4.0)),
        fx.Jpeg(int(rng.integers(70, 91))),
    )
    return Look(_camera(), effects)


def _c_bench_mat(rng: np.random.Generator) -> Look:
    """A front-lit bench on a green mat: colour, roll and tilt, shadow, highlights."""
    fx = _fx()
    pose = fx.CameraPose(
        roll_deg=_u(rng, -2.5, 2.5), tilt_deg=_u(rng, 2.0, 6.0), tilt_axis_deg=_u(rng, 0, 180)
    )
    effects = (
        pose,
        fx.Rod(end="flat"),
        _sheet(rng, "cutting_mat"),
        _front(rng, specular=_u(rng, 40.0, 100.0)),
        fx.SensorNoise(_u(rng, 2.0, 4.0)),
        fx.Jpeg(int(rng.integers(70, 91))),
    )
    return Look(_camera(), effects, colour=True, board=True)


def _c_harsh(rng: np.random.Generator) -> Look:
    """Everything at once, strong: graph paper, low lamp, glare, blur, noise, JPEG, pose."""
    fx = _fx()
    pose = fx.CameraPose(
        roll_deg=_sign(rng) * _u(rng, 1.0, 3.0),
        tilt_deg=_u(rng, 4.0, 8.0),
        tilt_axis_deg=_u(rng, 0, 180),
    )
    effects = (
        pose,
        fx.Rod(end="oblique", cut_deg=_u(rng, -30, 30), colour=(0.25, 0.25, 0.25)),
        _sheet(rng, "graph_paper"),
        _front(rng, elevation_deg=_u(rng, 45, 55), specular=_u(rng, 80, 160), ambient=0.35),
        fx.Glare(_u(rng, -15, 15), _u(rng, 5, 25), _u(rng, 2.0, 5.0), _u(rng, 40, 100)),
        fx.DefocusBlur(_u(rng, 1.0, 2.0)),
        fx.SensorNoise(_u(rng, 5.0, 8.0)),
        fx.Jpeg(int(rng.integers(40, 61))),
    )
    return Look(_camera(), effects, board=True)


CONDITIONS: tuple[Condition, ...] = (
    Condition("backlit", "backlit, plain: the reference", _c_backlit),
    Condition("roll", "camera rolled 0.5-3 deg", _c_roll),
    Condition("tilt", "camera tilted 4-10 deg (board on the jig)", _c_tilt),
    Condition("flat_end", "end cut flat", _c_flat),
    Condition("oblique_end", "end cut 10-35 deg off square", _c_oblique),
    Condition(
        "tip_curl", "curvature largest at the tip, flat end", _c_flat, families=("tip_curl",)
    ),
    Condition("paper", "front-lit on paper", _c_paper),
    Condition("graph_paper", "backlit through graph paper", _c_graph_back),
    Condition("graph_front", "front-lit on graph paper", _c_graph_front),
    Condition("cutting_mat", "front-lit on a green cutting mat, colour", _c_mat),
    Condition("light_rod", "light rod on dark cloth", _c_light_rod),
    Condition("low_contrast", "backlit, contrast 0.15-0.25", _c_low_contrast),
    Condition("highlights", "glossy rod, lamp at 45-65 deg", _c_highlights),
    Condition("shadows", "low lamp (40-50 deg): long shadows", _c_shadows),
    Condition("noise", "sensor noise 6-10 grey levels", _c_noise),
    Condition("jpeg", "JPEG quality 30-50", _c_jpeg),
    Condition("blur", "defocus 1.5-3 px and motion 2-5 px", _c_blur),
    Condition("colour", "red rod on a blue card, colour", _c_colour),
    Condition("lens", "barrel distortion (coefficients known)", _c_lens),
    Condition("glare", "glare spot and uneven light", _c_glare),
    Condition("thin_rod", "rod 2.5 px wide", _c_thin),
    Condition("res_320x240", "320 x 240 at 5 px/mm", _c_res(320, 240, 5.0)),
    Condition("res_1280x720", "1280 x 720 at 13 px/mm", _c_res(1280, 720, 13.0)),
    Condition("res_1920x1080", "1920 x 1080 at 20 px/mm (wide rod)", _c_res(1920, 1080, 20.0)),
    Condition("backlit_lab", _c_backlit_lab.__doc__ or "", _c_backlit_lab, combined=True),
    Condition("bench_mat", _c_bench_mat.__doc__ or "", _c_bench_mat, combined=True),
    Condition("harsh", _c_harsh.__doc__ or "", _c_harsh, combined=True),
)
"""The lab conditions, single ones first, then three combined ones."""


# ------------------------------------------------------------------------ shapes
@dataclass
class _Shapes:
    """Postures of the three families, drawn to fit a camera."""

    rng: np.random.Generator
    robots: list[Any] = field(default_factory=list)

    def draw(self, family: str, camera: Any) -> tuple[np.ndarray, float]:
        from amscr_ros.rig.camera import random_smooth_shape, shape_fits, shape_from_angles

        for _ in range(200):
            if family == "smooth":
                shape, _ = random_smooth_shape(self.rng, camera, n=2000)
            elif family == "tip_curl":
                u = (np.arange(2000) + 0.5) / 2000
                tip = self.rng.uniform(-3.3, 3.3)
                shape = shape_from_angles(tip * u ** self.rng.uniform(2.0, 4.0))
            else:
                shape = self._elastica()
            if shape_fits(shape, camera):
                d = np.diff(shape, axis=0)
                truth = float(np.unwrap(np.arctan2(-d[:, 0], d[:, 1]))[-1])
                return shape, truth
        raise BenchInputError(f"no {family} posture fits the camera {camera}")

    def _elastica(self) -> np.ndarray:
        from amscr_ros.model import equilibrium
        from amscr_ros.rig.robot_config import load_robot

        if not self.robots:
            self.robots = [
                load_robot(name).with_(n=40, discretization="trapezoid")
                for name in ("conventional", "linear_optimal")
            ]
        robot = self.robots[int(self.rng.integers(0, len(self.robots)))]
        phi = self.rng.uniform(-math.pi, math.pi)
        magnitude = self.rng.uniform(2e3, 30e3)
        eq = equilibrium(robot, phi, magnitude_a_per_m=magnitude)
        return np.asarray(robot.smooth_shape(eq.theta, samples=2001))


# ------------------------------------------------------------------ calibration
def _calibrate(look: Look, rng: np.random.Generator) -> tuple[Any, dict[str, float]]:
    """Calibrate a session as a lab would; and how far off the calibration is."""
    from amscr_ros.rig.camera import arc_shape
    from amscr_ros.rig.camera_effects import Background, CameraPose, LensDistortion
    from amscr_ros.rig.camera_scene import image_of_plane, render_frame
    from amscr_ros.vision.calibration import (
        Intrinsics,
        calibrate_zero_field,
        default_matrix,
        refine_with_board,
    )
    from amscr_ros.vision.geometry import image_angle

    cam = look.camera
    lenses = [e for e in look.effects if isinstance(e, LensDistortion)]
    intr = None
    if lenses:  # a lens calibrated on a board: its coefficients are known
        k = default_matrix(cam.width_px, cam.height_px, cam.focal_px)
        intr = Intrinsics(k, tuple(lenses[0].coefficients.tolist()))
    zero = render_frame(
        arc_shape(0.0, n=400), cam, list(look.effects), rng, 0.0, colour=look.colour
    )
    assert zero is not None
    cal = calibrate_zero_field(
        zero,
        free_length_mm=25.0,
        robot_width_mm=cam.robot_width_mm,
        clamp_block_width_mm=cam.clamp_block_width_mm,
        clamp_block_length_mm=cam.clamp_block_length_mm,
        intrinsics=intr,
        focal_px=cam.focal_px,
    )
    pose = next((e for e in look.effects if isinstance(e, CameraPose)), None)
    if look.board:
        keep = [e for e in look.effects if e.effect_name in ("camera_pose", "lens_distortion")]
        # a board clear of the robot and the clamp (the renderer always draws them)
        board = Background(
            kind="checkerboard", pitch_mm=2.0, offset_x_mm=-13.0, offset_y_mm=14.0, texture=0.01
        )
        img = render_frame(arc_shape(0.0, n=50), cam, [*keep, board], rng, 0.0)
        assert img is not None
        cal = refine_with_board(cal, img, board=(9, 6), square_mm=2.0)
    base, ahead = image_of_plane([[0.0, 0.0], [0.0, 1.0]], cam, pose, None)
    du, dv = ahead - base
    truth_roll = math.degrees(image_angle(du, dv))
    truth_scale = math.hypot(du, dv)
    return cal, {
        "roll_error_deg": cal.roll_deg - truth_roll,
        "scale_error_pct": 100.0 * (cal.px_per_mm / truth_scale - 1.0),
    }


# -------------------------------------------------------------------- measuring
def run_condition(
    condition: Condition,
    *,
    sessions: int = 4,
    frames: int = 25,
    seed: int = 0,
    options: TrackerOptions | None = None,
    stages: Any = None,
) -> dict[str, Any]:
    """Measure the tracker on one condition (see the module docstring).

    ``stages`` (a :class:`~amscr_ros.vision.tip.Stages`) replaces the tracker's stages
    (:func:`fit_confidence` records the confidence's features that way).

    Returns
    -------
    dict
        The per-frame records (``errors_deg`` (NaN when invalid), ``confidence``,
        ``reasons``, ``ms``), the calibration errors per session, and the summary
        (:func:`summarize`).
    """
    import cv2

    from amscr_ros.rig.camera_scene import render_frame
    from amscr_ros.vision.errors import CalibrationError
    from amscr_ros.vision.tracker import Tracker

    rng = np.random.default_rng([seed, *map(ord, condition.name)])
    shapes = _Shapes(rng)
    errors: list[float] = []
    conf: list[float] = []
    reasons: list[str] = []
    ms: list[float] = []
    cal_errors: list[dict[str, float]] = []
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for _ in range(sessions):
            look = condition.draw(rng)
            try:
                cal, cal_err = _calibrate(look, rng)
            except CalibrationError as err:
                cal_errors.append({"failed": 1.0})
                for _ in range(frames):
                    errors.append(math.nan)
                    conf.append(0.0)
                    reasons.append(f"calibration: {err}")
                    ms.append(math.nan)
                continue
            cal_errors.append(cal_err)
            tracker = (
                Tracker(cal, options) if stages is None else Tracker(cal, options, stages=stages)
            )
            for i in range(frames):
                family = condition.families[i % len(condition.families)]
                shape, truth = shapes.draw(family, look.camera)
                img = render_frame(
                    shape, look.camera, list(look.effects), rng, 0.0, colour=look.colour
                )
                t0 = time.perf_counter()
                res = tracker.measure(img)
                ms.append((time.perf_counter() - t0) * 1e3)
                errors.append(math.degrees(res.tip_angle_rad - truth) if res.valid else math.nan)
                conf.append(float(res.confidence))
                reasons.append(res.reason)
    finally:
        cv2.setNumThreads(threads)
    out = {
        "condition": condition.name,
        "what": condition.what,
        "combined": condition.combined,
        "errors_deg": errors,
        "confidence": conf,
        "reasons": reasons,
        "ms": ms,
        "calibration": cal_errors,
    }
    out["summary"] = summarize(out)
    return out


def summarize(run: dict[str, Any]) -> dict[str, float]:
    """Median/p95/max |error| (valid frames), invalid %, wrong %, time, calibration."""
    err = np.asarray(run["errors_deg"], dtype=float)
    valid = np.isfinite(err)
    a = np.abs(err[valid])
    conf = np.asarray(run["confidence"], dtype=float)[valid]
    ms = np.asarray(run["ms"], dtype=float)
    ms = ms[np.isfinite(ms)]
    good = a <= GOOD_DEG
    trusted = conf >= CONFIDENCE_THRESHOLD
    cal = [c for c in run["calibration"] if "failed" not in c]
    return {
        "frames": float(err.size),
        "median_deg": float(np.median(a)) if a.size else math.nan,
        "p95_deg": float(np.percentile(a, 95)) if a.size else math.nan,
        "max_deg": float(a.max()) if a.size else math.nan,
        "invalid_pct": 100.0 * float(np.mean(~valid)) if err.size else math.nan,
        "wrong_pct": 100.0 * float(np.mean(a > WRONG_DEG)) if a.size else math.nan,
        "trusted_good_pct": 100.0 * float(np.mean(good[trusted])) if trusted.any() else math.nan,
        "good_trusted_pct": 100.0 * float(np.mean(trusted[good])) if good.any() else math.nan,
        "ms_median": float(np.median(ms)) if ms.size else math.nan,
        "roll_error_deg": max((abs(c["roll_error_deg"]) for c in cal), default=math.nan),
        "scale_error_pct": max((abs(c["scale_error_pct"]) for c in cal), default=math.nan),
        "calibration_failed": float(len(run["calibration"]) - len(cal)),
    }


def _meets(summary: dict[str, float], combined: bool) -> bool:
    t = COMBINED_TARGETS if combined else SINGLE_TARGETS
    return (
        summary["median_deg"] <= t["median"]
        and summary["p95_deg"] <= t["p95"]
        and summary["invalid_pct"] <= t["invalid"]
        and summary["wrong_pct"] <= t["wrong"]
    )


def _cell(x: float, fmt: str) -> str:
    return "-" if not math.isfinite(x) else format(x, fmt)


def section_tracker(options: BenchOptions) -> SectionResult:
    """The benchmark section: every condition, its table row, the targets met."""
    quick = options.quick
    extra = options.extra
    sessions = int(extra.get("tracker_sessions", 2 if quick else 4))
    frames = int(extra.get("tracker_frames", 6 if quick else 25))
    only: Sequence[str] | None = extra.get("tracker_conditions")
    chosen = [c for c in CONDITIONS if not only or c.name in only]
    runs = [run_condition(c, sessions=sessions, frames=frames) for c in chosen]
    lines = [
        "## The tracker in lab conditions",
        "",
        f"{sessions} sessions x {frames} frames per condition (each session a set-up drawn "
        "within the condition and calibrated from one zero-field frame, with a board for "
        "a tilted camera). Errors of the tip angle over the valid frames; wrong: valid "
        f"and more than {WRONG_DEG:g} deg off; trusted: confidence >= "
        f"{CONFIDENCE_THRESHOLD:g}; cal.: the worst session's roll (deg) and scale (%) "
        "errors; time: median per frame, one thread.",
        "",
        "| condition | median deg | p95 deg | max deg | invalid % | wrong % | "
        "trusted within 1 deg % | within 1 deg trusted % | cal. roll / scale | ms | target |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        s = run["summary"]
        ok = "met" if _meets(s, run["combined"]) else "not met"
        cal = f"{_cell(s['roll_error_deg'], '.3f')} / {_cell(s['scale_error_pct'], '.2f')}" + (
            f" ({int(s['calibration_failed'])} failed)" if s["calibration_failed"] else ""
        )
        lines.append(
            f"| {run['condition']}{' (combined)' if run['combined'] else ''}: {run['what']} "
            f"| {_cell(s['median_deg'], '.2f')} | {_cell(s['p95_deg'], '.2f')} "
            f"| {_cell(s['max_deg'], '.1f')} | {_cell(s['invalid_pct'], '.1f')} "
            f"| {_cell(s['wrong_pct'], '.1f')} | {_cell(s['trusted_good_pct'], '.1f')} "
            f"| {_cell(s['good_trusted_pct'], '.1f')} | {cal} | {_cell(s['ms_median'], '.1f')} "
            f"| {ok} |"
        )
    data = {run["condition"]: run["summary"] for run in runs}
    return SectionResult(lines, {"conditions": data, "runs": runs})


# ------------------------------------------------------------------------ timing
def bench_tracker(
    n_frames: int = 200,
    *,
    seed: int = 0,
    effects: Sequence[object] = (),
    options: TrackerOptions | None = None,
    warmup: int = 5,
) -> dict[str, Any]:
    """Time :func:`~amscr_ros.vision.tip.measure_tip` on random smooth postures.

    Parameters
    ----------
    n_frames : int
        Number of timed frames (1..100000), each a different random posture with tip
        angles up to +-200 deg, rendered by the default camera before timing starts.
    seed : int
        Seed of the postures (and of the effects' random stream).
    effects : sequence of camera effects
        Applied to every frame before timing (e.g. ``[SensorNoise(3.0)]``); default ideal.
    options : TrackerOptions, optional
        Tracker options.
    warmup : int
        Untimed calls before the timed ones (caches, first-call costs).

    Returns
    -------
    dict
        ``n_frames``; ``median_ms``, ``p95_ms``, ``max_ms``, ``mean_ms``: wall time of
        one measurement (ms, single thread); ``render_median_ms``: time to render one
        frame; ``valid_fraction``; ``max_angle_error_deg``, ``rms_angle_error_deg``,
        ``max_position_error_mm`` over the valid frames.
    """
    if (
        isinstance(n_frames, bool)
        or not isinstance(n_frames, (int, np.integer))
        or not 1 <= n_frames <= 100_000
    ):
        raise BenchInputError(f"n_frames must be a whole number in [1, 100000], got {n_frames!r}")
    import cv2

    from amscr_ros.rig.camera import DEFAULT_CAMERA, random_smooth_shape
    from amscr_ros.rig.camera_scene import render_frame
    from amscr_ros.vision.tip import measure_tip

    opts = options if options is not None else TrackerOptions()
    spec = DEFAULT_CAMERA
    rng = np.random.default_rng(seed)
    frames, truths, render_s = [], [], []
    for _ in range(int(n_frames)):
        shape, tip = random_smooth_shape(rng, spec, n=2000)
        t0 = time.perf_counter()
        img = render_frame(shape, spec, list(effects), rng, 0.0)
        render_s.append(time.perf_counter() - t0)
        frames.append(img)
        truths.append((tip, shape[-1, 0] * 1e3, shape[-1, 1] * 1e3))
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for i in range(min(max(0, int(warmup)), len(frames))):
            measure_tip(frames[i], spec, options=opts)
        times, ang_err, pos_err = [], [], []
        for img, (tip, x_mm, y_mm) in zip(frames, truths, strict=True):
            t0 = time.perf_counter()
            res = measure_tip(img, spec, options=opts)
            times.append(time.perf_counter() - t0)
            if res.valid:
                ang_err.append(math.degrees(res.tip_angle_rad - tip))
                pos_err.append(math.hypot(res.tip_x_mm - x_mm, res.tip_y_mm - y_mm))
    finally:
        cv2.setNumThreads(threads)
    ms = np.asarray(times) * 1e3
    ang = np.asarray(ang_err)
    return {
        "n_frames": int(n_frames),
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "max_ms": float(ms.max()),
        "mean_ms": float(ms.mean()),
        "render_median_ms": float(np.median(render_s) * 1e3),
        "valid_fraction": len(ang_err) / len(frames),
        "max_angle_error_deg": float(np.abs(ang).max()) if ang.size else math.nan,
        "rms_angle_error_deg": float(np.sqrt(np.mean(ang**2))) if ang.size else math.nan,
        "max_position_error_mm": float(max(pos_err)) if pos_err else math.nan,
    }


def _replace_options(options: TrackerOptions | None, **kw: Any) -> TrackerOptions:
    return replace(options if options is not None else TrackerOptions(), **kw)


# ------------------------------------------------------------- the confidence's fit
TRAINING_SEEDS = (101, 102)
"""Seeds of the frames :func:`fit_confidence` fits on (the benchmark runs seed 0)."""


def fit_confidence(
    *,
    seeds: Sequence[int] = TRAINING_SEEDS,
    sessions: int = 2,
    frames: int = 25,
    ridge: float = 1e-3,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Fit the confidence's logistic map (:mod:`amscr_ros.vision.confidence`).

    Every condition is run on the training ``seeds`` (not the benchmark's) with a
    confidence stage that records :func:`~amscr_ros.vision.confidence.features` of each
    frame that passes the length check; the label is "within :data:`GOOD_DEG` of the
    truth"; the fit is a ridge-regularised logistic regression (Newton steps).

    Returns
    -------
    dict
        ``coefficients`` (intercept first, as
        :data:`~amscr_ros.vision.confidence.COEFFICIENTS`); ``reference``: the median
        features of the frames within 1 deg (as
        :data:`~amscr_ros.vision.confidence.REFERENCE`); ``frames``, ``good`` (the
        fraction of good frames) and the separation at :data:`CONFIDENCE_THRESHOLD` on
        the training frames (``trusted_good_pct``, ``good_trusted_pct``); and the
        training frames: ``x``
        (features), ``y`` (labels), ``errors_deg`` (|error|) and ``conditions``.
    """
    from amscr_ros.vision import confidence as conf_mod
    from amscr_ros.vision.tip import DEFAULT_STAGES

    rows: list[np.ndarray] = []
    record: list[np.ndarray] = []

    def recorder(frame: Any, march: Any, tangent: Any, world: Any, opts: Any) -> Any:
        refused = conf_mod.length_check(world, opts)
        if refused is not None:
            return refused
        record.append(conf_mod.features(frame, march, tangent, world, opts))
        return 1.0

    stages = replace(DEFAULT_STAGES, confidence=recorder)
    labels: list[float] = []
    errors: list[float] = []
    names: list[str] = []
    for seed in seeds:
        for cond in CONDITIONS:
            record.clear()
            run = run_condition(cond, sessions=sessions, frames=frames, seed=seed, stages=stages)
            err = np.asarray(run["errors_deg"], dtype=float)
            ok = err[np.isfinite(err)]
            assert len(ok) == len(record)
            rows.extend(record)
            labels.extend((np.abs(ok) <= GOOD_DEG).astype(float).tolist())
            errors.extend(np.abs(ok).tolist())
            names.extend([cond.name] * len(ok))
            if progress is not None:
                progress(f"{seed} {cond.name}: {len(ok)} frames")
    x = np.asarray(rows, dtype=float)
    y = np.asarray(labels, dtype=float)
    a = np.hstack([np.ones((len(x), 1)), x])
    beta = np.zeros(a.shape[1])
    pen = ridge * len(y) * np.eye(a.shape[1])
    pen[0, 0] = 0.0
    for _ in range(50):
        p = 1.0 / (1.0 + np.exp(-np.clip(a @ beta, -50, 50)))
        grad = a.T @ (y - p) - pen @ beta
        hess = (a * (p * (1 - p))[:, None]).T @ a + pen
        step = np.linalg.solve(hess, grad)
        beta += step
        if float(np.abs(step).max()) < 1e-8:
            break
    p = 1.0 / (1.0 + np.exp(-np.clip(a @ beta, -50, 50)))
    trusted, good = p >= CONFIDENCE_THRESHOLD, y > 0.5
    return {
        "coefficients": [float(b) for b in beta],
        "features": list(conf_mod.FEATURES),
        "frames": int(len(y)),
        "good": float(y.mean()) if len(y) else math.nan,
        "trusted_good_pct": 100.0 * float(good[trusted].mean()) if trusted.any() else math.nan,
        "good_trusted_pct": 100.0 * float(trusted[good].mean()) if good.any() else math.nan,
        "x": x,
        "y": y,
        "reference": [float(v) for v in np.median(x[y > 0.5], axis=0)] if len(y) else [],
        "errors_deg": np.asarray(errors, dtype=float),
        "conditions": names,
    }


if __name__ == "__main__":  # python -m amscr_ros.bench.tracker --fit-confidence
    import sys

    if sys.argv[1:] != ["--fit-confidence"]:
        raise SystemExit("usage: python -m amscr_ros.bench.tracker --fit-confidence")
    fit = fit_confidence(progress=lambda line: print(line, file=sys.stderr, flush=True))
    print({k: v for k, v in fit.items() if k not in ("x", "y", "errors_deg", "conditions")})
