"""Camera effects.

Each changes the frame only as named; the pipeline order; lens distortion with a matching
CameraInfo.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from amscr_ros.rig import scene
from amscr_ros.rig.camera import (
    DEFAULT_CAMERA,
    CameraError,
    arc_shape,
    camera_info,
    camera_matrix,
    render_robot,
    world_to_pixel,
)
from amscr_ros.rig.camera_effects import (
    CAMERA_EFFECT_ORDER,
    DefocusBlur,
    DroppedFrames,
    Glare,
    Jpeg,
    LensDistortion,
    MotionBlur,
    Occluder,
    SensorNoise,
    UnevenLighting,
    apply_camera_effects,
    distortion_coefficients,
)
from amscr_ros.rig.errors import SceneError

EFFECTS = {
    "sensor_noise": SensorNoise,
    "defocus_blur": DefocusBlur,
    "motion_blur": MotionBlur,
    "lens_distortion": LensDistortion,
    "uneven_lighting": UnevenLighting,
    "glare": Glare,
    "occluder": Occluder,
    "jpeg": Jpeg,
    "dropped_frames": DroppedFrames,
}
REPROJECTION_TOL_PX = 0.05


@pytest.fixture
def frame() -> np.ndarray:
    return render_robot(arc_shape(math.radians(60.0)))


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


# --------------------------------------------------------------------- registry
def test_all_effects_registered_under_camera():
    assert set(EFFECTS) == set(CAMERA_EFFECT_ORDER)
    for name, cls in EFFECTS.items():
        assert scene.effect_class("camera", name) is cls
        assert cls.effect_group == "camera" and cls.effect_name == name
        cls()  # every parameter has a valid default


@pytest.mark.parametrize(
    ("name", "params", "culprit"),
    [
        ("sensor_noise", {"sigma": -1.0}, "sigma"),
        ("defocus_blur", {"radius_px": 80.0}, "radius_px"),
        ("motion_blur", {"length_px": -2.0}, "length_px"),
        ("lens_distortion", {"k1": 3.0}, "k1"),
        ("lens_distortion", {"k1": -1.0, "k2": -1.0}, "k1"),  # folds the image
        ("lens_distortion", {"p1": 0.5}, "p1"),
        ("uneven_lighting", {"vignette": 1.5}, "vignette"),
        ("glare", {"radius_mm": 0.0}, "radius_mm"),
        ("occluder", {"shape": "star"}, "shape"),
        ("occluder", {"grey": 300.0}, "grey"),
        ("dropped_frames", {"probability": 1.5}, "probability"),
        ("jpeg", {"quality": 101}, "quality"),
    ],
)
def test_invalid_parameters_name_the_culprit(name, params, culprit):
    with pytest.raises(SceneError, match=culprit):
        scene.build_effect("camera", name, params)


def test_built_from_scene_parameters():
    effect = scene.build_effect("camera", "sensor_noise", {"sigma": 3})
    assert effect == SensorNoise(sigma=3.0)
    sc = scene.scene_from_dict(
        {"effects": {"camera": {"lens_distortion": {"k1": -0.1}, "glare": {}}}}
    )
    np.testing.assert_allclose(
        distortion_coefficients(sc.effects_in("camera")), [-0.1, 0, 0, 0, 0]
    )


# ------------------------------------------------------------------ pipeline
def test_no_effects_returns_the_frame_unchanged(frame):
    assert apply_camera_effects(frame, [], rng(), 0.0) is frame
    assert apply_camera_effects(frame, {}, rng(), 0.0) is frame


@pytest.mark.parametrize("name", sorted(EFFECTS))
def test_effects_never_change_their_input(frame, name):
    before = frame.copy()
    out = EFFECTS[name]().apply(frame, rng(), 0.0)
    np.testing.assert_array_equal(frame, before)
    if out is not None:
        assert out.dtype == np.uint8 and out.shape == frame.shape and out is not frame


def test_pipeline_runs_in_physical_order(frame):
    effects = [
        DroppedFrames(0.0),
        SensorNoise(4.0),
        Glare(),
        UnevenLighting(),
        LensDistortion(k1=-0.1),
        DefocusBlur(2.0),
        MotionBlur(4.0, 30.0),
        Occluder(),
        Jpeg(60),
    ]
    forward = apply_camera_effects(frame, effects, rng(3), 0.0)
    backward = apply_camera_effects(frame, effects[::-1], rng(3), 0.0)
    np.testing.assert_array_equal(forward, backward)
    # by hand, in CAMERA_EFFECT_ORDER
    by_name = {e.effect_name: e for e in effects}
    r = rng(3)
    manual = frame
    for name in CAMERA_EFFECT_ORDER:
        manual = by_name[name].apply(manual, r, 0.0)
    np.testing.assert_array_equal(forward, manual)


def test_noise_comes_after_blur(frame):
    noise, blur = SensorNoise(5.0), DefocusBlur(3.0)
    out = apply_camera_effects(frame, [noise, blur], rng(1), 0.0)
    expected = noise.apply(blur.apply(frame, rng(1), 0.0), rng(1), 0.0)
    np.testing.assert_array_equal(out, expected)


def test_pipeline_rejects_bad_input(frame):
    with pytest.raises(CameraError, match="uint8"):
        apply_camera_effects(frame.astype(np.float32), [SensorNoise()], rng(), 0.0)
    with pytest.raises(CameraError, match=r"\(H, W, 3\)"):
        apply_camera_effects(np.dstack([frame] * 2), [SensorNoise()], rng(), 0.0)
    colour = apply_camera_effects(np.dstack([frame] * 3), [SensorNoise(), Glare()], rng(), 0.0)
    assert colour is not None and colour.shape == (*frame.shape, 3)
    with pytest.raises(CameraError, match="not a camera effect"):
        apply_camera_effects(frame, [object()], rng(), 0.0)


# ------------------------------------------------------------------ each effect
def flat(level: int = 128) -> np.ndarray:
    return np.full(DEFAULT_CAMERA.shape, level, np.uint8)


def test_sensor_noise_statistics_and_seed():
    out = SensorNoise(sigma=4.0).apply(flat(), rng(7), 0.0).astype(float)
    assert abs(out.mean() - 128.0) < 0.05
    assert out.std() == pytest.approx(4.0, rel=0.02)
    again = SensorNoise(sigma=4.0).apply(flat(), rng(7), 0.0)
    np.testing.assert_array_equal(out, again)
    np.testing.assert_array_equal(SensorNoise(0.0).apply(flat(), rng(), 0.0), flat())


def test_defocus_blurs_edges_and_keeps_levels():
    img = flat(200)
    img[:, 320:] = 50
    out = DefocusBlur(radius_px=3.0).apply(img, rng(), 0.0).astype(int)
    row = out[240]
    assert row[300] == 200 and row[340] == 50  # far from the edge: unchanged
    assert 50 < row[318] < 200 and 50 < row[321] < 200  # the edge is spread over the disc
    assert (np.diff(row) <= 0).all()  # monotonic, no ringing
    np.testing.assert_array_equal(DefocusBlur(0.0).apply(img, rng(), 0.0), img)
    np.testing.assert_array_equal(DefocusBlur(3.0).apply(flat(90), rng(), 0.0), flat(90))


def test_motion_blur_streaks_along_its_direction_only():
    # a thin horizontal and a thin vertical line; the streak at 90 deg (toward -x) is horizontal
    img = flat(200)
    img[240, 100:200] = 0
    img[300:400, 400] = 0
    out = MotionBlur(length_px=9.0, angle_deg=90.0).apply(img, rng(), 0.0).astype(int)
    assert out[240, 150] == 0  # along the streak the horizontal line is unchanged
    assert out[239, 150] == 200 and out[241, 150] == 200
    assert out[350, 400] > 150 and out[350, 403] < 200  # the vertical line is smeared sideways
    vertical = MotionBlur(length_px=9.0, angle_deg=0.0).apply(img, rng(), 0.0).astype(int)
    assert vertical[350, 400] == 0 and vertical[240, 150] > 150 and vertical[243, 150] < 200


def test_uneven_lighting_gradient_and_vignette():
    out = UnevenLighting(gradient=0.4, gradient_angle_deg=90.0, vignette=0.0).apply(
        flat(100), rng(), 0.0
    )
    # brighter toward 90 deg = -x = the left of the image
    assert out[240, 0] > out[240, 320] > out[240, 639]
    assert out[240, 0] == pytest.approx(120, abs=1) and out[240, 639] == pytest.approx(80, abs=1)
    assert (out[:, 320] == out[0, 320]).all()  # no change along the other direction
    vig = UnevenLighting(gradient=0.0, vignette=0.5).apply(flat(100), rng(), 0.0)
    assert vig[240, 320] == 100 and vig[0, 0] == pytest.approx(50, abs=1)
    np.testing.assert_array_equal(
        UnevenLighting(gradient=0.0, vignette=0.0).apply(flat(100), rng(), 0.0), flat(100)
    )


def test_glare_is_a_bright_spot_at_its_position():
    glare = Glare(x_mm=5.0, y_mm=10.0, radius_mm=2.0, intensity=80.0)
    out = glare.apply(flat(100), rng(), 0.0).astype(int)
    u, v = np.round(world_to_pixel([0.005, 0.010])).astype(int)
    assert out[v, u] == 180
    assert out[v, u + 20] == pytest.approx(100 + 80 * math.exp(-0.5), abs=1)  # one sigma away
    assert out[v, u + 100] == 100
    assert Glare(intensity=255.0).apply(flat(200), rng(), 0.0).max() == 255  # saturates, no wrap


def test_occluder_covers_only_its_area():
    rect = Occluder(shape="rect", x_mm=0.0, y_mm=10.0, width_mm=4.0, height_mm=2.0, grey=0.0)
    out = rect.apply(flat(200), rng(), 0.0)
    u, v = world_to_pixel([0.0, 0.010])
    assert out[int(v), int(u)] == 0
    assert out[int(v), int(u) + 19] == 0 and out[int(v), int(u) + 21] == 200  # 2 mm half width
    assert out[int(v) - 9, int(u)] == 0 and out[int(v) - 11, int(u)] == 200  # 1 mm half height
    assert (out < 200).sum() == pytest.approx(40 * 20, abs=2 * (40 + 20))
    disc = Occluder(shape="disc", x_mm=0.0, y_mm=10.0, width_mm=4.0, height_mm=4.0, grey=0.0)
    dout = disc.apply(flat(200), rng(), 0.0).astype(float)
    covered = (200.0 - dout).sum() / 200.0
    assert covered == pytest.approx(math.pi * 20**2, rel=0.01)
    assert dout[int(v) - 15, int(u) + 15] == 200  # corner of the square, outside the disc


def test_dropped_frames_probability():
    img = flat()
    assert DroppedFrames(1.0).apply(img, rng(), 0.0) is None
    assert DroppedFrames(0.0).apply(img, rng(), 0.0) is not None
    r = rng(11)
    drops = sum(DroppedFrames(0.3).apply(img, r, 0.0) is None for _ in range(2000))
    assert drops / 2000 == pytest.approx(0.3, abs=0.04)
    assert apply_camera_effects(img, [SensorNoise(), DroppedFrames(1.0)], rng(), 0.0) is None


# ------------------------------------------------------------ lens distortion
def test_lens_distortion_matches_camera_info():
    lens = LensDistortion(k1=-0.25, k2=0.05, p1=0.002, p2=-0.001)
    d = distortion_coefficients([SensorNoise(), lens])
    np.testing.assert_allclose(d, [-0.25, 0.05, 0.002, -0.001, 0.0])
    info = camera_info(DEFAULT_CAMERA, distortion=d)
    np.testing.assert_allclose(info["d"], d)
    # a small blob in the ideal image lands where CameraInfo's model says it does
    vv, uu = np.mgrid[0:480, 0:640]
    for u0, v0 in [(500.3, 100.7), (80.2, 400.6), (320.0, 240.0)]:
        blob = (200.0 * np.exp(-((uu - u0) ** 2 + (vv - v0) ** 2) / (2 * 2.5**2))).astype(np.uint8)
        out = lens.apply(blob, rng(), 0.0).astype(float)
        cu, cv = (out * uu).sum() / out.sum(), (out * vv).sum() / out.sum()
        back = cv2.undistortPoints(
            np.array([[[cu, cv]]]), info["k"], info["d"], P=info["k"]
        ).ravel()
        np.testing.assert_allclose(back, [u0, v0], atol=REPROJECTION_TOL_PX)
        expected = cv2.projectPoints(
            np.array([[(u0 - 319.5) / 800.0, (v0 - 239.5) / 800.0, 1.0]]),
            np.zeros(3),
            np.zeros(3),
            camera_matrix(),
            d,
        )[0].ravel()
        np.testing.assert_allclose([cu, cv], expected, atol=REPROJECTION_TOL_PX)
        # barrel distortion (k1 < 0) pulls points toward the centre
        assert math.hypot(cu - 319.5, cv - 239.5) <= math.hypot(u0 - 319.5, v0 - 239.5) + 1e-9
    assert distortion_coefficients(None).tolist() == [0.0] * 5


def test_zero_distortion_is_identity(frame):
    np.testing.assert_array_equal(LensDistortion().apply(frame, rng(), 0.0), frame)


def test_only_one_lens():
    with pytest.raises(CameraError, match="at most one"):
        distortion_coefficients([LensDistortion(k1=0.1), LensDistortion(k1=0.2)])
