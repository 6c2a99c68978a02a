"""The tracker and its calibration in the lab conditions issue 11 found hard.

A few frames per condition family, from the lab renderer with fixed seeds; the
thresholds are loose (the benchmark, ``amscr bench --only tracker``, measures them).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amscr_ros.rig.camera import DEFAULT_CAMERA, arc_shape
from amscr_ros.rig.camera_effects import Background, CameraPose, Lighting, Rod
from amscr_ros.rig.camera_scene import image_of_plane, render_frame
from amscr_ros.vision import Tracker
from amscr_ros.vision.calibration import calibrate_zero_field
from amscr_ros.vision.confidence import FEATURES, features, logistic
from amscr_ros.vision.frame import Frame, prepare_frame
from amscr_ros.vision.geometry import image_angle
from amscr_ros.vision.options import TrackerOptions


def _truth_roll(pose: CameraPose | None) -> float:
    base, ahead = image_of_plane([[0.0, 0.0], [0.0, 1.0]], DEFAULT_CAMERA, pose)
    du, dv = ahead - base
    return math.degrees(image_angle(du, dv))


def _frame(shape: np.ndarray, effects: list, seed: int, colour: bool = False) -> np.ndarray:
    img = render_frame(
        shape, DEFAULT_CAMERA, effects, np.random.default_rng(seed), 0.0, colour=colour
    )
    assert img is not None
    return img


def _tip(shape: np.ndarray) -> float:
    d = np.diff(shape, axis=0)
    return float(np.unwrap(np.arctan2(-d[:, 0], d[:, 1]))[-1])


MAT = Background(kind="cutting_mat", angle_deg=-1.1, offset_x_mm=6.5, offset_y_mm=7.9, seed=3)
FRONT = Lighting(mode="front", elevation_deg=65.0, azimuth_deg=17.0, ambient=0.47)


def test_a_red_rod_on_a_blue_card_calibrates_as_dark():
    # lighter than the card in red, darker in the mean: the tracker's polarity is the mean
    pose = CameraPose(roll_deg=1.2)
    effects = [
        pose,
        Background(kind="plain", colour=(0.7, 0.55, 0.3), texture=0.03),
        FRONT,
        Rod(colour=(0.15, 0.2, 0.75)),
    ]
    cal = calibrate_zero_field(_frame(arc_shape(0.0, n=400), effects, 1, colour=True))
    assert cal.polarity == "dark"
    assert cal.roll_deg == pytest.approx(_truth_roll(pose), abs=0.05)
    assert cal.px_per_mm == pytest.approx(DEFAULT_CAMERA.px_per_mm, rel=0.003)


def test_a_low_lamp_shadow_does_not_stop_the_calibration():
    effects = [
        Background(kind="paper", seed=5),
        Lighting(mode="front", elevation_deg=45.0, azimuth_deg=60.0, ambient=0.3),
        Rod(),
    ]
    cal = calibrate_zero_field(_frame(arc_shape(0.0, n=400), effects, 2))
    assert cal.roll_deg == pytest.approx(_truth_roll(None), abs=0.05)
    assert cal.px_per_mm == pytest.approx(DEFAULT_CAMERA.px_per_mm, rel=0.003)


def test_the_mat_lines_do_not_stop_the_march():
    # the mat's light lines used to leave foreground on both sides of each line in the
    # sheet estimate: the march stopped within a millimetre of the clamp exit
    tracker = Tracker(DEFAULT_CAMERA, TrackerOptions(expected_length_mm=None))
    for k, deg in enumerate((-25.0, 10.0, 40.0)):
        shape = arc_shape(math.radians(deg), n=400)
        img = _frame(shape, [MAT, FRONT, Rod()], 10 + k, colour=True)
        frame = prepare_frame(img, DEFAULT_CAMERA, TrackerOptions())
        assert isinstance(frame, Frame) and float(frame.fg.min()) >= 0.0
        res = tracker.measure(img)
        xy = res.centreline_mm
        assert xy.shape[0] > 2
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        assert length > 15.0, (deg, res.reason)


def test_the_confidence_is_a_logistic_map_of_its_features():
    from amscr_ros.vision.confidence import COEFFICIENTS

    assert len(COEFFICIENTS) == len(FEATURES) + 1
    img = _frame(arc_shape(0.5, n=400), [Rod()], 4)
    res = Tracker(DEFAULT_CAMERA).measure(img)
    assert res.valid and res.confidence >= 0.5
    assert logistic(np.zeros(len(FEATURES)), (50.0, *[0.0] * len(FEATURES))) == pytest.approx(1.0)
    assert callable(features)


@pytest.mark.parametrize("seed", [21, 22])
def test_a_front_lit_glossy_rod_on_a_mat_calibrates(seed):
    # its edges are darker than its middle and a highlight runs along it: the core found
    # across the piece was a 2 px stripe, and the scale from it failed the width check
    pose = CameraPose(roll_deg=-1.4)
    lamp = Lighting(
        mode="front", elevation_deg=62.0, azimuth_deg=-35.0, ambient=0.45, specular=70.0
    )
    effects = [pose, Rod(end="flat"), MAT, lamp]
    cal = calibrate_zero_field(_frame(arc_shape(0.0, n=400), effects, seed, colour=True))
    assert cal.polarity == "dark"
    assert cal.roll_deg == pytest.approx(_truth_roll(pose), abs=0.2)
    assert cal.px_per_mm == pytest.approx(DEFAULT_CAMERA.px_per_mm, rel=0.005)
