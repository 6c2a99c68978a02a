"""Camera calibration (amscr_ros.vision.calibration): render with a known pose, recover it.

The frames come from the lab renderer (amscr_ros.rig.camera_scene), which draws through
the camera's pose and lens; the truth is that pose's homography.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from amscr_ros.rig.camera import DEFAULT_CAMERA, CameraSpec, arc_shape, shape_from_angles
from amscr_ros.rig.camera_effects import (
    Background,
    CameraPose,
    LensDistortion,
    Lighting,
    Rod,
    SensorNoise,
)
from amscr_ros.rig.camera_scene import image_of_plane, render_frame
from amscr_ros.vision import Tracker
from amscr_ros.vision.calibration import (
    CameraCalibration,
    Intrinsics,
    calibrate_intrinsics,
    calibrate_zero_field,
    default_matrix,
    load_calibration,
    refine_with_board,
    save_calibration,
)
from amscr_ros.vision.errors import CalibrationError
from amscr_ros.vision.geometry import image_angle

# the targets, with room for the test's few frames
ROLL_TOL_DEG = 0.05
SCALE_TOL = 0.003
BASE_TOL_PX = 0.3
STRAIGHT = arc_shape(0.0, n=400)


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def truth(camera: CameraSpec, pose: CameraPose | None) -> tuple[np.ndarray, float, float]:
    """Base pixel, roll (deg) and px/mm of the rig in the ideal image."""
    base, ahead = image_of_plane([[0.0, 0.0], [0.0, 1.0]], camera, pose)
    du, dv = ahead - base
    return base, math.degrees(image_angle(du, dv)), math.hypot(du, dv)


def zero_field(camera: CameraSpec, effects: list, seed: int = 0) -> np.ndarray:
    img = render_frame(STRAIGHT, camera, effects, rng(seed), 0.0)
    assert img is not None
    return img


@pytest.mark.parametrize(
    ("roll", "end", "extra"),
    [
        (0.0, "round", []),
        (2.3, "round", [SensorNoise(4.0)]),
        (-1.7, "flat", []),
        (0.8, "round", [Background(kind="graph_paper", angle_deg=3.0, offset_x_mm=0.4)]),
    ],
)
def test_zero_field_round_trip(roll, end, extra):
    pose = CameraPose(roll_deg=roll)
    cal = calibrate_zero_field(zero_field(DEFAULT_CAMERA, [pose, Rod(end=end), *extra]))
    base, want_roll, scale = truth(DEFAULT_CAMERA, pose)
    assert cal.roll_deg == pytest.approx(want_roll, abs=ROLL_TOL_DEG)
    assert cal.px_per_mm == pytest.approx(scale, rel=SCALE_TOL)
    assert math.hypot(cal.base_u_px - base[0], cal.base_v_px - base[1]) < BASE_TOL_PX
    assert cal.rod_end == end or (end == "flat" and cal.rod_end == "cut")
    assert cal.polarity == "dark"


def test_zero_field_other_camera_front_lit_light_rod():
    camera = CameraSpec(
        width_px=800, height_px=600, px_per_mm=12.0, base_u_px=400.3, base_v_px=340.6
    )
    pose = CameraPose(roll_deg=-2.0)
    effects = [
        pose,
        Background(kind="cloth"),
        Lighting(mode="front", elevation_deg=70.0),
        Rod(colour=(0.85, 0.85, 0.85)),
    ]
    cal = calibrate_zero_field(zero_field(camera, effects), robot_width_mm=1.0)
    base, want_roll, scale = truth(camera, pose)
    assert cal.polarity == "light"
    assert cal.roll_deg == pytest.approx(want_roll, abs=ROLL_TOL_DEG)
    assert cal.px_per_mm == pytest.approx(scale, rel=SCALE_TOL)
    assert (cal.width_px, cal.height_px) == (800, 600)


def test_zero_field_through_a_known_lens():
    lens = LensDistortion(k1=-0.2, k2=0.03)
    k = default_matrix(DEFAULT_CAMERA.width_px, DEFAULT_CAMERA.height_px, DEFAULT_CAMERA.focal_px)
    intr = Intrinsics(k, tuple(lens.coefficients.tolist()))
    cal = calibrate_zero_field(zero_field(DEFAULT_CAMERA, [lens, Rod()]), intrinsics=intr)
    base, want_roll, scale = truth(DEFAULT_CAMERA, None)
    assert cal.roll_deg == pytest.approx(want_roll, abs=ROLL_TOL_DEG)
    assert cal.px_per_mm == pytest.approx(scale, rel=SCALE_TOL)
    assert cal.distortion == pytest.approx(tuple(lens.coefficients))


def test_a_board_on_the_jig_gives_the_tilted_plane():
    pose = CameraPose(roll_deg=1.0, tilt_deg=9.0, tilt_axis_deg=30.0)
    cal = calibrate_zero_field(zero_field(DEFAULT_CAMERA, [pose, Rod()]))
    # the board clear of the robot and the clamp, which the renderer always draws
    board = Background(
        kind="checkerboard", pitch_mm=2.0, offset_x_mm=-13.0, offset_y_mm=14.0, texture=0.0
    )
    img = render_frame(arc_shape(0.0, n=20), DEFAULT_CAMERA, [pose, board], rng(), 0.0)
    refined = refine_with_board(cal, img, board=(9, 6), square_mm=2.0)
    assert refined.homography is not None
    # the refined mapping puts the workspace where the camera sees it; the zero-field one
    # alone is off by the tilt's perspective
    pts = np.array([[x, y] for x in (-20.0, 0.0, 20.0) for y in (0.0, 12.0, 25.0)])
    want = image_of_plane(pts, DEFAULT_CAMERA, pose)
    got = refined.view.image_of_rig(pts)
    before = cal.view.image_of_rig(pts)
    assert np.hypot(*(got - want).T).max() < 0.5
    assert np.hypot(*(before - want).T).max() > 3.0


def test_intrinsics_from_board_images():
    lens = LensDistortion(k1=-0.15)
    images = []
    for i, (tilt, axis, roll) in enumerate(
        [(0, 0, 0), (20, 0, 5), (20, 90, -5), (20, 180, 10), (20, 270, -10), (25, 45, 0)]
    ):
        board = Background(
            kind="checkerboard", pitch_mm=2.0, offset_x_mm=-13.0 - i, offset_y_mm=12.0 + i
        )
        pose = CameraPose(roll_deg=roll, tilt_deg=tilt, tilt_axis_deg=axis)
        img = render_frame(arc_shape(0.0, n=20), DEFAULT_CAMERA, [pose, lens, board], rng(), 0.0)
        images.append(img)
    intr = calibrate_intrinsics(images, board=(9, 6), square_mm=2.0)
    assert intr.images_used >= 5
    assert intr.reprojection_error_px < 0.3
    assert intr.camera_matrix[0, 0] == pytest.approx(DEFAULT_CAMERA.focal_px, rel=0.03)
    assert intr.distortion[0] == pytest.approx(-0.15, abs=0.05)


def test_the_tracker_through_a_calibration_of_a_rolled_camera():
    pose = CameraPose(roll_deg=2.5)
    cal = calibrate_zero_field(zero_field(DEFAULT_CAMERA, [pose, Rod()]))
    tracker = Tracker(cal)
    n = 2000
    u = (np.arange(n) + 0.5) / n
    for tip_deg in (-120.0, 40.0, 150.0):
        shape = shape_from_angles(math.radians(tip_deg) * u**1.5)
        img = render_frame(shape, DEFAULT_CAMERA, [pose, Rod()], rng(), 0.0)
        res = tracker.measure(img)
        d = np.diff(shape, axis=0)
        want = float(np.unwrap(np.arctan2(-d[:, 0], d[:, 1]))[-1])
        assert res.valid, res.reason
        assert math.degrees(res.tip_angle_rad - want) == pytest.approx(0.0, abs=0.5)
        assert (
            math.hypot(res.tip_x_mm - shape[-1, 0] * 1e3, res.tip_y_mm - shape[-1, 1] * 1e3) < 0.2
        )


# ----------------------------------------------------------------- refusals
def test_refusals_say_why():
    with pytest.raises(CalibrationError, match="no robot found"):
        calibrate_zero_field(np.full(DEFAULT_CAMERA.shape, 200, np.uint8))
    bent = shape_from_angles(np.linspace(0.0, 0.8, 500))
    with pytest.raises(CalibrationError, match="not straight"):
        calibrate_zero_field(render_frame(bent, DEFAULT_CAMERA, [Rod()], rng(), 0.0))
    with pytest.raises(CalibrationError, match="wide"):
        calibrate_zero_field(zero_field(DEFAULT_CAMERA, [Rod()]), free_length_mm=60.0)
    low = CameraSpec(base_v_px=200.0)  # the straight robot runs out of the top
    with pytest.raises(CalibrationError, match="border"):
        calibrate_zero_field(zero_field(low, [Rod()]))
    with pytest.raises(CalibrationError, match="uint8"):
        calibrate_zero_field(np.zeros((10, 10), np.float32))  # type: ignore[arg-type]
    with pytest.raises(CalibrationError, match="free_length_mm"):
        calibrate_zero_field(zero_field(DEFAULT_CAMERA, [Rod()]), free_length_mm=-1.0)


def test_no_clamp_is_refused():
    img = zero_field(DEFAULT_CAMERA, [Rod()])
    img[301:, :] = img[10, 10]  # paint the clamp (and the clamped rod) over with the panel
    with pytest.raises(CalibrationError, match="clamp"):
        calibrate_zero_field(img)


# -------------------------------------------------------------------- files
def test_file_round_trip(tmp_path):
    cal = calibrate_zero_field(zero_field(DEFAULT_CAMERA, [CameraPose(roll_deg=1.0), Rod()]))
    path = save_calibration(cal, tmp_path / "sub" / "camera.yaml")
    assert load_calibration(path) == cal


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (None, "does not exist"),
        ("a: [1, 2", "cannot be read"),
        ("just: text\n", "not a camera calibration"),
        ("amscr_camera_calibration: 99\n", "version"),
        ("amscr_camera_calibration: 1\nimage: {width_px: 640}\n", "missing or malformed"),
    ],
)
def test_bad_files_are_refused_in_one_line(tmp_path, content, words):
    path = tmp_path / "camera.yaml"
    if content is not None:
        path.write_text(content)
    with pytest.raises(CalibrationError, match=words) as info:
        load_calibration(path)
    assert "\n" not in str(info.value)


def test_a_malformed_value_is_named(tmp_path):
    cal = CameraCalibration(
        width_px=640,
        height_px=480,
        camera_matrix=((800.0, 0.0, 319.5), (0.0, 800.0, 239.5), (0.0, 0.0, 1.0)),
        distortion=None,
        base_u_px=320.0,
        base_v_px=300.0,
        roll_deg=0.0,
        px_per_mm=10.0,
    )
    data = cal.as_dict()
    data["rig_frame"]["px_per_mm"] = -3.0
    path = tmp_path / "camera.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(CalibrationError, match="px_per_mm"):
        load_calibration(path)
