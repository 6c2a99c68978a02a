"""Tip tracker (amscr_ros.vision.tip) on frames of the simulated camera."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from amscr_ros.bench.common import BenchInputError
from amscr_ros.bench.tracker import bench_tracker
from amscr_ros.rig.camera import (
    DEFAULT_CAMERA,
    CameraSpec,
    arc_shape,
    random_smooth_shape,
    render_robot,
    shape_from_angles,
    world_to_pixel,
)
from amscr_ros.rig.camera_effects import (
    DefocusBlur,
    DroppedFrames,
    Glare,
    LensDistortion,
    MotionBlur,
    Occluder,
    SensorNoise,
    UnevenLighting,
    apply_camera_effects,
    distortion_coefficients,
)
from amscr_ros.vision import TipResult, TrackerOptions, TrackerOptionsError, measure_tip

# tolerances of this module, in one place
IDEAL_ANGLE_DEG = 0.5
IDEAL_POSITION_MM = 0.3
EFFECTS_ANGLE_DEG = 2.0
EFFECTS_RMS_DEG = 1.0
EFFECTS_POSITION_MM = 0.3
N_RANDOM = 40
FUZZ_ANGLE_DEG = 3.0
FUZZ_POSITION_MM = 0.5

SPEC = DEFAULT_CAMERA


def errors(result: TipResult, shape: np.ndarray, tip_rad: float) -> tuple[float, float]:
    """(angle error deg, position error mm) of a valid result."""
    assert result.valid, result.reason
    angle = math.degrees(result.tip_angle_rad - tip_rad)
    pos = math.hypot(result.tip_x_mm - shape[-1, 0] * 1e3, result.tip_y_mm - shape[-1, 1] * 1e3)
    return angle, pos


def assert_invalid(result: TipResult, *words: str) -> None:
    assert isinstance(result, TipResult)
    assert not result.valid
    assert result.reason and all(w in result.reason for w in words), result.reason
    assert math.isnan(result.tip_angle_rad) and result.confidence == 0.0


# ---------------------------------------------------------------- ideal frames
@pytest.mark.parametrize(
    "deg",
    [
        -200.0,
        -150.0,
        -123.0,
        -90.0,
        -45.0,
        -10.0,
        0.0,
        5.0,
        30.0,
        60.0,
        99.0,
        123.0,
        160.0,
        180.0,
        200.0,
    ],
)
def test_arcs_ideal(deg):
    shape = arc_shape(math.radians(deg), n=1000)
    res = measure_tip(render_robot(shape, SPEC), SPEC)
    angle, pos = errors(res, shape, math.radians(deg))
    assert abs(angle) < IDEAL_ANGLE_DEG
    assert pos < IDEAL_POSITION_MM
    assert 0.8 <= res.confidence <= 1.0
    assert res.length_mm == pytest.approx(25.0, abs=0.1)


def test_angle_is_unwrapped():
    # curled past 180 deg: 200 deg, not -160 deg; and the mirror image
    for deg in (200.0, -200.0, 185.0):
        res = measure_tip(render_robot(arc_shape(math.radians(deg)), SPEC), SPEC)
        assert math.degrees(res.tip_angle_rad) == pytest.approx(deg, abs=IDEAL_ANGLE_DEG)


def test_random_smooth_profiles_ideal():
    rng = np.random.default_rng(20240601)
    worst_angle = worst_pos = 0.0
    for _ in range(N_RANDOM):
        shape, tip = random_smooth_shape(rng, SPEC)
        angle, pos = errors(measure_tip(render_robot(shape, SPEC), SPEC), shape, tip)
        worst_angle, worst_pos = max(worst_angle, abs(angle)), max(worst_pos, pos)
    assert worst_angle < IDEAL_ANGLE_DEG
    assert worst_pos < IDEAL_POSITION_MM


def test_centreline_is_ordered_from_clamp_to_tip():
    shape = arc_shape(math.radians(150.0))
    res = measure_tip(render_robot(shape, SPEC), SPEC)
    c = res.centreline_mm
    assert c.ndim == 2 and c.shape[1] == 2 and c.shape[0] > 50
    np.testing.assert_allclose(c[0], [0.0, 0.0])
    np.testing.assert_allclose(c[-1], [res.tip_x_mm, res.tip_y_mm])
    # every point on the arc, and arc length increasing
    radius = 25.0 / math.radians(150.0)
    np.testing.assert_allclose(np.hypot(c[:, 0] + radius, c[:, 1]), radius, atol=0.02)
    ang = np.unwrap(np.arctan2(c[:, 1], c[:, 0] + radius))
    assert (np.diff(ang) > 0).all()


def test_colour_frames_are_converted():
    shape = arc_shape(math.radians(45.0))
    mono = render_robot(shape, SPEC)
    ref = measure_tip(mono, SPEC)
    for img in (
        cv2.cvtColor(mono, cv2.COLOR_GRAY2BGR),
        cv2.cvtColor(mono, cv2.COLOR_GRAY2BGRA),
        mono[:, :, None],
    ):
        res = measure_tip(img, SPEC)
        assert res.valid and res.tip_angle_rad == pytest.approx(ref.tip_angle_rad, abs=1e-9)


def test_previous_angle_does_not_move_a_clean_measurement():
    img = render_robot(arc_shape(math.radians(80.0)), SPEC)
    a = measure_tip(img, SPEC)
    for prev in (0.0, math.radians(80.0), -3.0, 10.0):
        assert measure_tip(img, SPEC, previous_tip_angle_rad=prev) == a


def test_other_scale_and_base():
    spec = CameraSpec(
        width_px=800,
        height_px=600,
        px_per_mm=12.0,
        base_u_px=400.3,
        base_v_px=340.6,
        robot_width_mm=1.2,
    )
    shape = arc_shape(math.radians(-110.0))
    angle, pos = errors(measure_tip(render_robot(shape, spec), spec), shape, math.radians(-110.0))
    assert abs(angle) < IDEAL_ANGLE_DEG and pos < IDEAL_POSITION_MM


# ------------------------------------------------------------- camera effects
MODERATE = [
    SensorNoise(3.0),
    DefocusBlur(1.5),
    UnevenLighting(gradient=0.4, gradient_angle_deg=30.0, vignette=0.3),
    MotionBlur(3.0, 45.0),
]


def test_moderate_effects():
    rng = np.random.default_rng(7)
    errs, pos_errs = [], []
    for _ in range(N_RANDOM // 2):
        shape, tip = random_smooth_shape(rng, SPEC)
        img = apply_camera_effects(render_robot(shape, SPEC), MODERATE, rng, 0.0)
        angle, pos = errors(measure_tip(img, SPEC), shape, tip)
        errs.append(angle)
        pos_errs.append(pos)
    assert np.abs(errs).max() < EFFECTS_ANGLE_DEG
    assert math.sqrt(np.mean(np.square(errs))) < EFFECTS_RMS_DEG
    assert max(pos_errs) < EFFECTS_POSITION_MM


@pytest.mark.parametrize(
    "effect",
    [
        SensorNoise(8.0),
        DefocusBlur(3.0),
        MotionBlur(8.0, 120.0),
        UnevenLighting(gradient=1.0, vignette=0.6),
    ],
    ids=lambda e: e.effect_name,
)
def test_single_strong_effects(effect):
    shape = arc_shape(math.radians(110.0))
    img = effect.apply(render_robot(shape, SPEC), np.random.default_rng(3), 0.0)
    angle, pos = errors(measure_tip(img, SPEC), shape, math.radians(110.0))
    assert abs(angle) < EFFECTS_ANGLE_DEG and pos < EFFECTS_POSITION_MM


def test_glare_on_the_tip():
    shape = arc_shape(math.radians(60.0))
    tip_mm = shape[-1] * 1e3
    img = Glare(x_mm=tip_mm[0], y_mm=tip_mm[1], radius_mm=3.0, intensity=120.0).apply(
        render_robot(shape, SPEC), np.random.default_rng(0), 0.0
    )
    angle, pos = errors(measure_tip(img, SPEC), shape, math.radians(60.0))
    assert abs(angle) < EFFECTS_ANGLE_DEG and pos < EFFECTS_POSITION_MM


def test_lens_distortion_with_matching_coefficients():
    lens = LensDistortion(k1=-0.25, k2=0.05, p1=0.001)
    options = TrackerOptions(distortion=tuple(distortion_coefficients([lens])))
    for deg in (-150.0, 60.0, 123.0):
        shape = arc_shape(math.radians(deg))
        img = lens.apply(render_robot(shape, SPEC), np.random.default_rng(0), 0.0)
        angle, pos = errors(measure_tip(img, SPEC, options=options), shape, math.radians(deg))
        assert abs(angle) < 1.0 and pos < IDEAL_POSITION_MM


def test_random_harsh_frames_are_right_or_refused():
    # random mixes of strong effects: every frame is either refused with a reason or
    # measured within FUZZ_ANGLE_DEG / FUZZ_POSITION_MM, never silently wrong, never raising
    rng = np.random.default_rng(123)
    valid = 0
    for _ in range(60):
        shape, tip = random_smooth_shape(rng, SPEC)
        tx, ty = shape[-1] * 1e3
        fx = []
        if rng.random() < 0.7:
            fx.append(SensorNoise(rng.uniform(0.0, 10.0)))
        if rng.random() < 0.5:
            fx.append(DefocusBlur(rng.uniform(0.0, 3.0)))
        if rng.random() < 0.4:
            fx.append(MotionBlur(rng.uniform(0.0, 8.0), rng.uniform(-180.0, 180.0)))
        if rng.random() < 0.5:
            fx.append(
                UnevenLighting(
                    rng.uniform(0.0, 1.0), rng.uniform(-180.0, 180.0), rng.uniform(0.0, 0.6)
                )
            )
        if rng.random() < 0.3:
            fx.append(
                Glare(
                    tx + rng.uniform(-5, 5),
                    ty + rng.uniform(-5, 5),
                    rng.uniform(1, 6),
                    rng.uniform(0, 200),
                )
            )
        if rng.random() < 0.3:
            fx.append(
                Occluder(
                    shape=str(rng.choice(["rect", "disc"])),
                    x_mm=rng.uniform(-25, 25),
                    y_mm=rng.uniform(-10, 28),
                    width_mm=rng.uniform(0.5, 6),
                    height_mm=rng.uniform(0.5, 6),
                    grey=rng.uniform(0, 255),
                )
            )
        if rng.random() < 0.3:
            fx.append(LensDistortion(k1=rng.uniform(-0.3, 0.1)))
        img = apply_camera_effects(render_robot(shape, SPEC), fx, rng, 0.0)
        d = distortion_coefficients(fx)
        res = measure_tip(
            img, SPEC, options=TrackerOptions(distortion=tuple(d)) if d.any() else TrackerOptions()
        )
        if res.valid:
            valid += 1
            assert abs(math.degrees(res.tip_angle_rad - tip)) < FUZZ_ANGLE_DEG, fx
            assert math.hypot(res.tip_x_mm - tx, res.tip_y_mm - ty) < FUZZ_POSITION_MM, fx
            assert 0.0 < res.confidence <= 1.0
        else:
            assert res.reason
    assert valid >= 50


# ------------------------------------------------------------- unusable frames
def test_occluded_tip_is_refused():
    shape = arc_shape(math.radians(60.0))
    tip_mm = shape[-1] * 1e3
    ideal = render_robot(shape, SPEC)
    for grey in (220.0, 120.0, 30.0):  # background-coloured, mid grey, dark
        occ = Occluder(
            shape="disc", x_mm=tip_mm[0], y_mm=tip_mm[1], width_mm=6.0, height_mm=6.0, grey=grey
        )
        assert_invalid(measure_tip(occ.apply(ideal, np.random.default_rng(0), 0.0), SPEC))
    occ = Occluder(
        shape="rect", x_mm=tip_mm[0], y_mm=tip_mm[1], width_mm=5.0, height_mm=5.0, grey=220.0
    )
    assert_invalid(measure_tip(occ.apply(ideal, np.random.default_rng(0), 0.0), SPEC), "length")


def test_dark_object_touching_the_robot_is_ambiguous():
    shape = arc_shape(math.radians(30.0))
    occ = Occluder(shape="rect", x_mm=-2.0, y_mm=12.0, width_mm=3.0, height_mm=3.0, grey=30.0)
    res = measure_tip(occ.apply(render_robot(shape, SPEC), np.random.default_rng(0), 0.0), SPEC)
    assert_invalid(res)
    assert "ambiguous" in res.reason or "visible length" in res.reason, res.reason
    assert res.centreline_mm.shape[0] > 1  # how far it got, for debugging


def test_dark_object_elsewhere_does_not_matter():
    shape = arc_shape(math.radians(30.0))
    occ = Occluder(shape="disc", x_mm=10.0, y_mm=5.0, width_mm=3.0, height_mm=3.0, grey=30.0)
    angle, _ = errors(
        measure_tip(occ.apply(render_robot(shape, SPEC), np.random.default_rng(0), 0.0), SPEC),
        shape,
        math.radians(30.0),
    )
    assert abs(angle) < IDEAL_ANGLE_DEG


def test_dropped_and_empty_frames():
    img = render_robot(arc_shape(0.3), SPEC)
    dropped = apply_camera_effects(img, [DroppedFrames(1.0)], np.random.default_rng(0), 0.0)
    assert_invalid(measure_tip(dropped, SPEC), "not a numpy array")
    assert_invalid(measure_tip(np.zeros((0, 0), np.uint8), SPEC), "empty")
    assert_invalid(measure_tip(np.zeros(SPEC.shape, np.uint8), SPEC), "too dark")
    assert_invalid(measure_tip(np.full(SPEC.shape, 220, np.uint8), SPEC), "no robot")
    no_robot = render_robot(
        np.array([[0.0, 0.0], [0.0, 1e-12]]), SPEC
    )  # background and clamp only
    assert_invalid(measure_tip(no_robot, SPEC), "no robot")


@pytest.mark.parametrize(
    ("image", "words"),
    [
        (np.zeros(SPEC.shape, np.float32), ("dtype", "float32")),
        (np.zeros(SPEC.shape, np.uint16), ("dtype",)),
        (np.zeros(SPEC.shape, bool), ("dtype",)),
        ([[0, 1], [2, 3]], ("list",)),
        ("frame", ("str",)),
        (np.zeros((100, 100), np.uint8), ("shape", "(100, 100)")),
        (np.zeros((1, 480, 640, 1), np.uint8), ("shape",)),
        (np.zeros((480, 640, 2), np.uint8), ("shape",)),
        (np.zeros(640, np.uint8), ("shape",)),
    ],
    ids=["float32", "uint16", "bool", "list", "str", "small", "4-D", "2-channel", "1-D"],
)
def test_invalid_inputs_give_invalid_results(image, words):
    assert_invalid(measure_tip(image, SPEC), *words)


def test_robot_leaving_the_frame():
    spec = CameraSpec(base_v_px=200.0)  # only 20 mm above the clamp
    assert_invalid(measure_tip(render_robot(arc_shape(0.0), spec), spec), "leaves the frame")
    spec = CameraSpec(base_u_px=500.0)
    assert_invalid(
        measure_tip(render_robot(arc_shape(math.radians(-90.0)), spec), spec), "leaves the frame"
    )


def test_curled_into_itself_or_the_clamp():
    n = 1000
    s = (np.arange(n) + 0.5) / n * 25.0
    curl = shape_from_angles(np.where(s < 10.0, 0.0, math.radians(345.0) * (s - 10.0) / 15.0))
    assert_invalid(measure_tip(render_robot(curl, SPEC), SPEC), "ambiguous")
    into_clamp = arc_shape(math.radians(300.0))
    assert_invalid(measure_tip(render_robot(into_clamp, SPEC), SPEC), "clamp")


def test_previous_angle_breaks_a_fork():
    # a Y: straight to 15 mm, then two symmetric 10 mm branches at +-35 deg
    from amscr_ros.rig.camera import _draw_rod

    a = math.radians(35.0)
    fork = np.array([0.0, 0.015])
    img = render_robot(
        np.vstack([[0.0, 0.0], fork, fork + 0.010 * np.array([-math.sin(a), math.cos(a)])]), SPEC
    )
    other = world_to_pixel(
        np.vstack([fork, fork + 0.010 * np.array([math.sin(a), math.cos(a)])]), SPEC
    )
    _draw_rod(img, other, 0.5 * SPEC.robot_width_mm * SPEC.px_per_mm, SPEC.robot_grey)
    options = TrackerOptions(expected_length_mm=None)
    assert_invalid(measure_tip(img, SPEC, options=options), "two branches")
    from amscr_ros.vision.frame import prepare_frame
    from amscr_ros.vision.march import march_centreline

    frame = prepare_frame(img, SPEC, options)
    for sign in (1.0, -1.0):
        march = march_centreline(frame, options, previous_tip_angle_rad=sign * a)
        assert march.tie_broken
        d = march.points[-1] - march.points[-4]
        assert math.degrees(math.atan2(-d[0], -d[1])) == pytest.approx(sign * 35.0, abs=3.0)
        # the kink is no robot's smooth shape: at most half confident, or refused
        res = measure_tip(img, SPEC, previous_tip_angle_rad=sign * a, options=options)
        if res.valid:
            assert math.degrees(res.tip_angle_rad) == pytest.approx(
                sign * 35.0, abs=IDEAL_ANGLE_DEG
            )
            assert res.confidence <= 0.5
        else:
            assert "unreliable" in res.reason


# ------------------------------------------------------------------ options
@pytest.mark.parametrize(
    ("kwargs", "culprit"),
    [
        ({"step_mm": 0.0}, "step_mm"),
        ({"fit_window_mm": float("nan")}, "fit_window_mm"),
        ({"expected_length_mm": -1.0}, "expected_length_mm"),
        ({"min_contrast": 1.5}, "min_contrast"),
        ({"tip_cap": "pointy"}, "tip_cap"),
        ({"distortion": (0.1, 0.2)}, "distortion"),
        ({"max_width_ratio": True}, "max_width_ratio"),
    ],
)
def test_options_validation(kwargs, culprit):
    with pytest.raises(TrackerOptionsError, match=culprit):
        TrackerOptions(**kwargs)


def test_length_check_can_be_disabled_and_flat_cap():
    shape = arc_shape(math.radians(40.0), length_m=0.020)
    img = render_robot(shape, SPEC)
    assert_invalid(measure_tip(img, SPEC), "length")
    res = measure_tip(img, SPEC, options=TrackerOptions(expected_length_mm=None))
    assert res.valid and res.length_mm == pytest.approx(20.0, abs=0.1)
    assert measure_tip(img, SPEC, options=TrackerOptions(expected_length_mm=20.0)).valid
    flat = measure_tip(img, SPEC, options=TrackerOptions(expected_length_mm=None, tip_cap="flat"))
    assert flat.length_mm == pytest.approx(res.length_mm + 0.5, abs=0.05)  # half a width further


def test_bad_camera_description_raises():
    with pytest.raises(TrackerOptionsError, match="px_per_mm"):
        measure_tip(np.zeros((480, 640), np.uint8), object())
    with pytest.raises(TrackerOptionsError, match="TrackerOptions"):
        measure_tip(np.zeros((480, 640), np.uint8), SPEC, options={"step_mm": 1.0})
    # any object with the camera fields will do (no rig import needed by the tracker)
    duck = type("Geom", (), {f.name: getattr(SPEC, f.name) for f in dataclasses.fields(SPEC)})()
    assert measure_tip(render_robot(arc_shape(0.5), SPEC), duck).valid


# ------------------------------------------------------------------ structure
def test_tracker_does_not_import_the_rig_or_ros():
    code = (
        "import sys, amscr_ros.vision, amscr_ros.vision.tip;"
        "bad = [m for m in sys.modules if m.startswith(('amscr_ros.rig', 'rclpy'))];"
        "assert not bad, bad"
    )
    root = Path(__file__).resolve().parents[2]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]),
    }
    subprocess.run([sys.executable, "-c", code], check=True, cwd=root, env=env)


def test_bench_tracker_reports_timing_without_asserting_it():
    report = bench_tracker(n_frames=6, warmup=1)
    assert report["n_frames"] == 6
    for key in ("median_ms", "p95_ms", "max_ms", "mean_ms", "render_median_ms"):
        assert math.isfinite(report[key]) and report[key] > 0.0
    assert report["valid_fraction"] == 1.0
    assert report["max_angle_error_deg"] < IDEAL_ANGLE_DEG
    with pytest.raises(BenchInputError, match="n_frames"):
        bench_tracker(n_frames=0)
