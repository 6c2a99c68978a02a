"""The lab renderer (amscr_ros.rig.camera_scene) and the render-stage camera effects.

What a frame shows, checked on the frame's pixels against the geometry it was drawn
from: the pose's homography, the rod's end, the sheet's lines, the lighting's polarity
and shadow, colour; and the pipeline (render stage first, then the other effects).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amscr_ros.rig.camera import DEFAULT_CAMERA, CameraError, arc_shape, render_robot
from amscr_ros.rig.camera_effects import (
    Background,
    CameraPose,
    Jpeg,
    LensDistortion,
    Lighting,
    Rod,
    SensorNoise,
    apply_camera_effects,
)
from amscr_ros.rig.camera_scene import (
    image_of_plane,
    plane_of_image,
    plane_to_image,
    render_frame,
    scene_look,
)
from amscr_ros.rig.errors import SceneError

SPEC = DEFAULT_CAMERA
STRAIGHT = arc_shape(0.0, n=200)


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def frame(effects, shape=STRAIGHT, colour=False):
    out = render_frame(shape, SPEC, effects, rng(), 0.0, colour=colour)
    assert out is not None
    return out


def test_without_render_effects_it_is_the_ideal_renderer_and_the_effects():
    shape = arc_shape(math.radians(70.0))
    want = apply_camera_effects(render_robot(shape, SPEC), [SensorNoise(2.0)], rng(), 0.0)
    got = render_frame(shape, SPEC, [SensorNoise(2.0)], rng(), 0.0)
    np.testing.assert_array_equal(got, want)


def test_apply_camera_effects_refuses_render_effects():
    with pytest.raises(CameraError, match="render_frame"):
        apply_camera_effects(render_robot(STRAIGHT), [Rod(end="flat")], rng(), 0.0)


def test_scene_look_splits_the_effects():
    look, rest = scene_look([Rod(end="flat"), SensorNoise(1.0), LensDistortion(k1=-0.1)])
    assert look is not None and look.rod.end == "flat"
    assert look.distortion[0] == pytest.approx(-0.1)  # drawn through the lens
    assert [e.effect_name for e in rest] == ["sensor_noise"]
    assert scene_look([SensorNoise(1.0)])[0] is None


def test_plane_mapping_without_pose_is_the_camera_mapping():
    h = plane_to_image(SPEC)
    np.testing.assert_allclose(h, [[10.0, 0.0, 320.0], [0.0, -10.0, 300.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("roll", [-3.0, 0.7, 2.0])
def test_roll_turns_the_rig_in_the_image(roll):
    pose = CameraPose(roll_deg=roll)
    base, ahead = image_of_plane([[0.0, 0.0], [0.0, 10.0]], SPEC, pose)
    du, dv = ahead - base
    # the camera turns counter-clockwise: the straight robot points right of up
    assert math.degrees(math.atan2(-du, -dv)) == pytest.approx(-roll, abs=1e-9)
    assert math.hypot(du, dv) / 10.0 == pytest.approx(SPEC.px_per_mm, rel=1e-9)


def test_tilt_keeps_the_image_centre_and_round_trips():
    pose = CameraPose(roll_deg=1.0, tilt_deg=12.0, tilt_axis_deg=30.0)
    centre = np.array([[(SPEC.width_px - 1) / 2.0, (SPEC.height_px - 1) / 2.0]])
    below = plane_of_image(centre, SPEC)  # the plane point under the ideal image centre
    np.testing.assert_allclose(image_of_plane(below, SPEC, pose), centre, atol=1e-9)
    pts = np.array([[0.0, 0.0], [12.0, 20.0], [-25.0, -5.0]])
    lens = (-0.1, 0.02, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(
        plane_of_image(image_of_plane(pts, SPEC, pose, lens), SPEC, pose, lens), pts, atol=1e-6
    )


def _dark_along_axis(img: np.ndarray) -> np.ndarray:
    """Darkness (0..1) along the straight robot's axis (column 320), rows 0..299."""
    return 1.0 - img[:300, 320].astype(float) / 220.0


@pytest.mark.parametrize(("end", "reach_mm"), [("round", 25.5), ("flat", 25.0)])
def test_the_rod_ends_where_its_end_says(end, reach_mm):
    img = frame([Rod(end=end)])
    dark = _dark_along_axis(img)
    rows = np.flatnonzero(dark > 0.5)
    top = rows.min() - 0.5  # the edge lies between the last light and first dark row
    assert (SPEC.base_v_px - top) / SPEC.px_per_mm == pytest.approx(reach_mm, abs=0.1)


def test_an_oblique_cut_is_lopsided():
    img = frame([Rod(end="oblique", cut_deg=30.0)])
    left = np.flatnonzero(img[:300, 317] < 110).min()
    right = np.flatnonzero(img[:300, 323] < 110).min()
    # a positive cut leaves the rod's left side (toward -x here) longer
    assert left < right - 1


def test_the_clamp_covers_the_clamped_rod():
    img = frame([Rod()])
    assert img[int(SPEC.base_v_px) + 30, 320] < 0.1 * 220  # dark clamp, backlit
    assert img[int(SPEC.base_v_px) + 30, 320 + 20] < 0.1 * 220
    assert img[int(SPEC.base_v_px) + 30, 320 + 40] > 200  # beside the block: the panel


def test_graph_paper_lines_have_their_pitch():
    img = frame([Background(kind="graph_paper", texture=0.0, line_strength=0.6)]).astype(float)
    row = img[45, :]  # a row of sheet between two horizontal lines, far from the robot
    spectrum = np.abs(np.fft.rfft(row - row.mean()))
    one_mm = row.size // 10  # 1 mm lines at 10 px/mm: 64 periods across the row
    assert spectrum[one_mm] > 5.0 * np.median(spectrum[40:90])


def test_front_light_light_rod_on_cloth_and_its_shadow():
    light_rod = frame(
        [Background(kind="cloth"), Lighting(mode="front"), Rod(colour=(0.85, 0.85, 0.85))]
    )
    assert light_rod[200, 320] > 3 * light_rod[200, 250]
    # lamp from +x (azimuth -90): the shadow falls toward -x, left of the rod
    img = frame(
        [
            Background(kind="plain"),
            Lighting(mode="front", azimuth_deg=-90.0, elevation_deg=45.0, ambient=0.3),
        ]
    ).astype(float)
    assert img[200, 320 - 12] < 0.6 * img[200, 320 + 12]


def test_colour_frames_and_the_green_mat():
    img = frame([Background(kind="cutting_mat"), Lighting(mode="front")], colour=True)
    assert img.shape == (*SPEC.shape, 3) and img.dtype == np.uint8
    b, g, r = img[60:120, 40:120].reshape(-1, 3).mean(axis=0)
    assert g > 1.5 * r and g > 1.5 * b
    grey = frame([Background(kind="cutting_mat"), Lighting(mode="front")])
    assert grey.shape == SPEC.shape


def test_jpeg_effect_on_mono_and_colour():
    img = frame([Rod()])
    out = Jpeg(30).apply(img, rng(), 0.0)
    assert out.shape == img.shape and out.dtype == np.uint8 and not np.array_equal(out, img)
    colour = frame([Rod()], colour=True)
    assert Jpeg(90).apply(colour, rng(), 0.0).shape == colour.shape


@pytest.mark.parametrize(
    ("make", "culprit"),
    [
        (lambda: CameraPose(roll_deg=60.0), "roll_deg"),
        (lambda: CameraPose(tilt_deg=-1.0), "tilt_deg"),
        (lambda: Rod(end="pointy"), "end"),
        (lambda: Rod(colour=(0.1, 0.1)), "colour"),
        (lambda: Background(kind="wallpaper"), "kind"),
        (lambda: Lighting(mode="side"), "mode"),
        (lambda: Lighting(elevation_deg=2.0), "elevation_deg"),
        (lambda: Jpeg(quality=0), "quality"),
    ],
)
def test_render_effects_validate_their_parameters(make, culprit):
    with pytest.raises(SceneError, match=culprit):
        make()
