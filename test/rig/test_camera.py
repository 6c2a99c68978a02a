"""Camera geometry, CameraInfo and the robot renderer (amscr_ros.rig.camera)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amscr_ros.errors import InputError
from amscr_ros.rig.camera import (
    DEFAULT_CAMERA,
    CameraError,
    CameraSpec,
    arc_shape,
    camera_info,
    pixel_to_world,
    random_smooth_shape,
    render_robot,
    shape_fits,
    shape_from_angles,
    world_to_pixel,
)

# tolerances of this module, in one place
ROUND_TRIP_PX = 1e-9
WIDTH_TOL_PX = 0.05  # rendered width vs 1 mm
CENTRE_TOL_PX = 0.02  # sub-pixel position of the rendered robot
ARC_SAMPLES = 4000


def darkness(img: np.ndarray, spec: CameraSpec = DEFAULT_CAMERA) -> np.ndarray:
    """Robot coverage 0..1 of each pixel on the plain background."""
    return (spec.background_grey - img.astype(float)) / (spec.background_grey - spec.robot_grey)


# ------------------------------------------------------------------- geometry
def test_defaults_fit_the_brief():
    spec = CameraSpec()
    assert spec.shape == (480, 640)
    assert (spec.width_px, spec.height_px, spec.fps, spec.px_per_mm) == (640, 480, 30.0, 10.0)
    assert (spec.base_u_px, spec.base_v_px) == (320.0, 300.0)
    assert spec.robot_width_mm == 1.0 and spec.clamp_length_mm == 5.0


def test_pixel_world_round_trip_batched():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.03, 0.03, size=(4, 7, 2))
    uv = world_to_pixel(xy)
    assert uv.shape == xy.shape
    np.testing.assert_allclose(world_to_pixel(pixel_to_world(uv)), uv, atol=ROUND_TRIP_PX)
    np.testing.assert_allclose(pixel_to_world(uv), xy, atol=1e-15)


def test_axes_directions():
    # +y (robot straight up) is up in the image, +x is to the right; 10 px per mm
    np.testing.assert_allclose(world_to_pixel([0.0, 0.0]), [320.0, 300.0])
    np.testing.assert_allclose(world_to_pixel([0.0, 0.001]), [320.0, 290.0])
    np.testing.assert_allclose(world_to_pixel([0.001, 0.0]), [330.0, 300.0])


def test_positive_angle_bends_left_in_world_and_image():
    shape = arc_shape(math.radians(30.0))
    assert shape[-1, 0] < 0.0 < shape[-1, 1]
    img = render_robot(shape)
    top = darkness(img)[: int(world_to_pixel(shape[-1])[1]) + 3]  # rows around the tip
    cols = np.nonzero(top > 0.5)[1]
    assert cols.mean() < DEFAULT_CAMERA.base_u_px  # the tip is left of the clamp


@pytest.mark.parametrize("deg", [-200.0, -30.0, 0.0, 45.0, 123.0, 200.0])
def test_image_direction_gives_model_angle(deg):
    shape = arc_shape(math.radians(deg), n=ARC_SAMPLES)
    du, dv = np.diff(world_to_pixel(shape[-2:]), axis=0)[0]
    got = math.atan2(-du, -dv)
    assert math.isclose(math.remainder(got - math.radians(deg), 2 * math.pi), 0.0, abs_tol=1e-3)


def test_arc_shape_is_constant_curvature_of_given_length():
    tip = math.radians(150.0)
    shape = arc_shape(tip, length_m=0.025, n=ARC_SAMPLES)
    seg = np.hypot(*np.diff(shape, axis=0).T)
    assert math.isclose(seg.sum(), 0.025, rel_tol=1e-6)
    radius = 0.025 / tip
    centre = np.array([-radius, 0.0])
    np.testing.assert_allclose(np.hypot(*(shape - centre).T), radius, rtol=1e-9)
    np.testing.assert_allclose(arc_shape(0.0, n=3), [[0, 0], [0, 0.0125], [0, 0.025]], atol=1e-15)


def test_shape_from_angles_matches_arc():
    n = 2000
    theta = math.radians(90.0) * (np.arange(n) + 0.5) / n
    poly = shape_from_angles(theta)
    assert poly.shape == (n + 1, 2)
    np.testing.assert_allclose(poly[0], [0.0, 0.0])
    np.testing.assert_allclose(poly[-1], arc_shape(math.radians(90.0))[-1], atol=1e-8)


# -------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "culprit"),
    [
        ({"px_per_mm": 0.0}, "px_per_mm"),
        ({"px_per_mm": float("nan")}, "px_per_mm"),
        ({"width_px": 8}, "width_px"),
        ({"base_u_px": 700.0}, "base_u_px"),
        ({"robot_grey": 300}, "robot_grey"),
        ({"robot_grey": 210}, "robot_grey"),
        ({"clamp_length_mm": 9.0}, "clamp_length_mm"),
        ({"fps": -1.0}, "fps"),
    ],
)
def test_spec_validation_names_the_parameter(kwargs, culprit):
    with pytest.raises(CameraError, match=culprit):
        CameraSpec(**kwargs)
    assert issubclass(CameraError, InputError)


@pytest.mark.parametrize(
    ("shape", "match"),
    [
        (np.array([[0.001, 0.0], [0.001, 0.02]]), "clamp exit"),
        (np.array([[0.0, 0.0], [np.nan, 0.02]]), "finite"),
        (np.zeros((3, 3)), "shape"),
        (np.zeros((1, 2)), "k >= 2"),
    ],
)
def test_render_rejects_bad_shapes(shape, match):
    with pytest.raises(CameraError, match=match):
        render_robot(shape)


def test_world_to_pixel_rejects_bad_points():
    with pytest.raises(CameraError, match="shape"):
        world_to_pixel(np.zeros((3, 3)))
    with pytest.raises(CameraError, match="finite"):
        pixel_to_world([np.inf, 0.0])


# -------------------------------------------------------------------- rendering
def test_frame_layout_and_grey_levels():
    spec = DEFAULT_CAMERA
    img = render_robot(arc_shape(0.0))
    assert img.dtype == np.uint8 and img.shape == (480, 640)
    assert img[20, 20] == spec.background_grey
    assert img[370, 300] == spec.clamp_grey  # clamp block, beside the clamped robot part
    assert img[200, 320] == spec.robot_grey  # free robot
    assert img[330, 320] == spec.robot_grey  # clamped part, drawn over the block
    assert img[360, 320] == spec.clamp_grey  # below the clamped 5 mm: block only
    empty = render_robot(np.array([[0.0, 0.0], [0.0, 1e-12]]))
    assert img[20, 20] == empty[20, 20] and (empty[100:250] == spec.background_grey).all()


@pytest.mark.parametrize("x_px", [0.0, 0.3, 0.5, 0.77])
def test_rendered_width_and_subpixel_centre(x_px):
    # a straight robot shifted by a fraction of a pixel: width 1 mm, centre where it should be
    spec = CameraSpec(base_u_px=320.0 + x_px)
    dark = darkness(render_robot(arc_shape(0.0), spec), spec)
    rows = dark[100:250]
    cols = np.arange(dark.shape[1])
    width = rows.sum(axis=1)
    centre = (rows * cols).sum(axis=1) / width
    np.testing.assert_allclose(width, 10.0, atol=WIDTH_TOL_PX)
    np.testing.assert_allclose(centre, 320.0 + x_px, atol=CENTRE_TOL_PX)


@pytest.mark.parametrize("deg", [17.0, 45.0, 73.0])
def test_rendered_width_of_tilted_robot(deg):
    # Above a horizontal cut, a straight strip has the area width x (axial length above
    # the cut), whatever its tilt; the tip adds a half disc.
    spec = DEFAULT_CAMERA
    a = math.radians(deg)
    length = 20.0  # mm
    shape = np.array([[0.0, 0.0], [-math.sin(a) * length * 1e-3, math.cos(a) * length * 1e-3]])
    dark = darkness(render_robot(shape), spec)
    keep = int(spec.base_v_px) - 8  # rows above v = 291.5, i.e. y > 0.85 mm (clear of the clamp)
    area = dark[:keep].sum() / spec.px_per_mm**2  # mm^2
    axial = length - 0.85 / math.cos(a)
    width = (area - math.pi * 0.5**2 / 2.0) / axial
    assert width == pytest.approx(1.0, abs=0.005)


def test_round_cap_at_the_tip():
    spec = DEFAULT_CAMERA
    dark = darkness(render_robot(arc_shape(0.0)), spec)
    column = dark[:, 320]
    # the centreline ends at v = 50; the cap adds half a width: the 50 % edge at v = 45
    edge = np.flatnonzero(column > 0.5)[0]
    frac = (column[edge] - 0.5) / (column[edge] - column[edge - 1])
    assert edge - frac == pytest.approx(44.5 + 0.5, abs=0.1)
    # and it is round: 4 px beside the axis the cap ends sqrt(5^2 - 4^2) = 3 px above the end
    side = dark[:, 324]
    assert np.flatnonzero(side > 0.5)[0] == pytest.approx(50 - 3, abs=1)


@pytest.mark.parametrize("deg", [-200.0, -123.0, 123.0, 200.0, 230.0])
def test_workspace_fits_the_default_frame(deg):
    assert shape_fits(arc_shape(math.radians(deg)), DEFAULT_CAMERA)


def test_curled_body_below_the_clamp_fits():
    # curvature near the base: the body dips below the clamp exit beside the clamp block
    n = 1000
    u = (np.arange(n) + 0.5) / n
    theta = math.radians(200.0) * (u + 1.0 * u * (1 - u) - 1.0 * u**2 * (1 - u))
    shape = shape_from_angles(theta)
    assert shape[:, 1].min() < -0.002  # really below the clamp exit
    assert shape_fits(shape, DEFAULT_CAMERA)


def test_shape_fits_rejects_leaving_frame_and_clamp_collision():
    assert not shape_fits(arc_shape(0.0, length_m=0.04))  # out at the top
    assert not shape_fits(arc_shape(math.radians(300.0)))  # the tip hits the clamp block


def test_random_smooth_shape_is_seeded_and_fits():
    a = random_smooth_shape(np.random.default_rng(5))
    b = random_smooth_shape(np.random.default_rng(5))
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1] and abs(a[1]) <= math.radians(200.0)
    assert shape_fits(a[0])


# -------------------------------------------------------------------- CameraInfo
def test_camera_info_layout():
    info = camera_info()
    assert info["width"] == 640 and info["height"] == 480
    assert info["distortion_model"] == "plumb_bob"
    k = info["k"]
    assert k.shape == (3, 3) and k[0, 0] == k[1, 1] == DEFAULT_CAMERA.focal_px
    assert (k[0, 2], k[1, 2]) == (319.5, 239.5)
    np.testing.assert_array_equal(info["r"], np.eye(3))
    np.testing.assert_array_equal(info["p"], np.hstack([k, np.zeros((3, 1))]))
    np.testing.assert_array_equal(info["d"], np.zeros(5))


def test_camera_info_reports_given_distortion():
    info = camera_info(DEFAULT_CAMERA, distortion=[-0.1, 0.02, 0.001, -0.002])
    np.testing.assert_allclose(info["d"], [-0.1, 0.02, 0.001, -0.002, 0.0])
    with pytest.raises(CameraError, match="4 or 5"):
        camera_info(distortion=[0.1, 0.2])
