"""The simulated top-view camera: geometry, CameraInfo and the robot renderer.

Image geometry (the one place it is defined)
---------------------------------------------
The camera looks straight down on the robot plane. World coordinates follow model.md:
the clamp exit is the origin, the straight robot points along +y, +x is to the right,
angles are measured from +y, counter-clockwise positive (a positive angle bends the
robot to the LEFT, toward -x). Images are mono8, row-major, ``image[v, u]``; the centre
of pixel (row v, column u) has the pixel coordinates (u, v) (OpenCV's convention), and
rows grow downward. With the scale ``s = px_per_mm`` and the base pixel
``(u0, v0) = (base_u_px, base_v_px)``::

    u = u0 + s * x_mm            x_mm = (u - u0) / s
    v = v0 - s * y_mm            y_mm = (v0 - v) / s

so an image direction (du, dv) has the model angle ``theta = atan2(-du, -dv)`` and the
tangent t = (-sin theta, cos theta) of the model appears as (du, dv) = (-sin theta,
-cos theta): a robot bent to +30 deg has its tip left of the clamp (u < u0).

The defaults (640 x 480 px, 10 px/mm, base at (320, 300)) fit the whole workspace of a
25 mm robot: 30 mm of image above the clamp exit, 18 mm below it and 32 mm on either
side, so the robot fits curled to tip angles beyond +-200 deg and with its body below the
clamp.

The camera model behind this mapping is a pinhole (``focal_px``) looking down from the
height ``focal_px / px_per_mm`` (mm) with its optical axis through the image centre
``((W - 1) / 2, (H - 1) / 2)``; camera x = world x, camera y = -world y, camera z =
-world z (right-handed). :func:`camera_info` reports that intrinsic matrix, so lens
distortion coefficients (plumb_bob) act on ``((u - cx) / f, (v - cy) / f)``.

What a frame shows
------------------
A backlit top view: a light background (``background_grey``), the robot dark
(``robot_grey``), drawn with its real in-plane width (``robot_width_mm``) as a
centreline polyline with round caps, anti-aliased with sub-pixel accuracy (the grey
level of a pixel is the area fraction covered, from the exact distance of the pixel
centre to the centreline). The clamp is a block of mid grey (``clamp_grey``) spanning
``x in [-clamp_block_width_mm / 2, +clamp_block_width_mm / 2]``,
``y in [-clamp_block_length_mm, 0]``; the clamped part of the robot (``clamp_length_mm``,
from y = -clamp_length_mm to the origin) is drawn on top of it, straight along +y.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from amscr_ros.params import spec_field, validate_fields
from amscr_ros.rig.errors import RigInputError, validate_array, validate_int, validate_scalar

__all__ = [
    "CameraError",
    "CameraSpec",
    "DEFAULT_CAMERA",
    "arc_shape",
    "camera_info",
    "camera_matrix",
    "pixel_to_world",
    "random_smooth_shape",
    "render_robot",
    "shape_fits",
    "shape_from_angles",
    "world_to_pixel",
]

SHAPE_START_TOLERANCE_M: float = 1e-6
"""How far (m) the first point of a rendered shape may be from the clamp exit (0, 0)."""

_DENSIFY_SPACING_PX = 0.5  # centreline sample spacing for the distance field, px


class CameraError(RigInputError):
    """Invalid camera parameter, point array or shape; the message names it."""


@dataclass(frozen=True)
class CameraSpec:
    """Geometry and look of the simulated top-view camera (see the module docstring).

    Parameters
    ----------
    width_px, height_px : int
        Image size, px (16..10000).
    fps : float
        Frame rate, 1/s, in [0.1, 1000].
    px_per_mm : float
        Scale in the robot plane, px/mm, in [0.001, 1000].
    base_u_px, base_v_px : float
        Pixel coordinates of the clamp exit (the world origin); inside the image.
    focal_px : float
        Pinhole focal length, px, in [0.001, 1e6]; only CameraInfo and lens distortion use it.
    robot_width_mm : float
        In-plane thickness of the robot, mm, in [0.001, 10].
    clamp_length_mm : float
        Clamped length of the robot, drawn below the origin, mm, in [0, clamp_block_length_mm].
    clamp_block_width_mm, clamp_block_length_mm : float
        Size of the clamp block below the origin, mm, in [0.001, 100]; the block is wider
        than the robot.

    The ranges of the single fields are their :func:`~amscr_ros.params.spec_field`
    metadata (:func:`amscr_ros.params.specs_of`), from which the ``rig_sim`` and
    ``tracker`` nodes declare their camera parameters.
    background_grey, robot_grey, clamp_grey : int
        Grey levels 0..255 of the background, the robot and the clamp block; the robot
        must differ from the background by at least 32 levels.
    """

    width_px: int = spec_field(640, "image width", unit="px", low=16, high=10000)
    height_px: int = spec_field(480, "image height", unit="px", low=16, high=10000)
    fps: float = spec_field(30.0, "camera frame rate", unit="1/s", low=0.1, high=1000.0)
    px_per_mm: float = spec_field(
        10.0, "scale in the robot plane", unit="px/mm", low=1e-3, high=1000.0
    )
    base_u_px: float = spec_field(
        320.0, "column of the clamp exit (inside the image)", unit="px", low=0.0, high=10000.0
    )
    base_v_px: float = spec_field(
        300.0, "row of the clamp exit (inside the image)", unit="px", low=0.0, high=10000.0
    )
    focal_px: float = spec_field(800.0, "pinhole focal length", unit="px", low=1e-3, high=1e6)
    robot_width_mm: float = spec_field(
        1.0, "in-plane width of the robot", unit="mm", low=1e-3, high=10.0
    )
    clamp_length_mm: float = spec_field(
        5.0,
        "clamped length drawn below the exit (within the block)",
        unit="mm",
        low=0.0,
        high=100.0,
    )
    clamp_block_width_mm: float = spec_field(
        6.0, "clamp block width (wider than the robot)", unit="mm", low=1e-3, high=100.0
    )
    clamp_block_length_mm: float = spec_field(
        8.0, "clamp block length", unit="mm", low=1e-3, high=100.0
    )
    background_grey: int = spec_field(220, "background grey level", low=0, high=255)
    robot_grey: int = spec_field(30, "robot grey level", low=0, high=255)
    clamp_grey: int = spec_field(110, "clamp block grey level", low=0, high=255)

    def __post_init__(self) -> None:
        # each field's own range (spec_field), then what the fields mean together
        validate_fields(self, error=CameraError)
        e = CameraError
        validate_scalar(
            "CameraSpec.base_u_px (inside the image)",
            self.base_u_px,
            low=0.0,
            high=self.width_px - 1.0,
            unit="px",
            error=e,
        )
        validate_scalar(
            "CameraSpec.base_v_px (inside the image)",
            self.base_v_px,
            low=0.0,
            high=self.height_px - 1.0,
            unit="px",
            error=e,
        )
        validate_scalar(
            "CameraSpec.clamp_block_width_mm (wider than the robot)",
            self.clamp_block_width_mm,
            low=self.robot_width_mm,
            high=100.0,
            low_open=True,
            unit="mm",
            error=e,
        )
        validate_scalar(
            "CameraSpec.clamp_length_mm (within the clamp block)",
            self.clamp_length_mm,
            low=0.0,
            high=self.clamp_block_length_mm,
            unit="mm",
            error=e,
        )
        if abs(self.robot_grey - self.background_grey) < 32:
            raise CameraError(
                f"CameraSpec.robot_grey={self.robot_grey} must differ from background_grey="
                f"{self.background_grey} by at least 32 grey levels"
            )

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape (height_px, width_px)."""
        return (self.height_px, self.width_px)

    @property
    def principal_point(self) -> tuple[float, float]:
        """Optical centre (cx, cy), px: the image centre."""
        return ((self.width_px - 1) / 2.0, (self.height_px - 1) / 2.0)


DEFAULT_CAMERA = CameraSpec()
"""The default camera: 640 x 480 mono8 at 30 fps, 10 px/mm, clamp exit at (320, 300)."""


def _spec(spec: CameraSpec | None) -> CameraSpec:
    if spec is None:
        return DEFAULT_CAMERA
    if not isinstance(spec, CameraSpec):
        raise CameraError(f"spec must be a CameraSpec, got {type(spec).__name__}")
    return spec


# ------------------------------------------------------------------------ geometry
def world_to_pixel(xy_m: ArrayLike, spec: CameraSpec | None = None) -> NDArray[np.float64]:
    """Pixel coordinates of points in the robot plane.

    Parameters
    ----------
    xy_m : array_like, shape (..., 2)
        Points (x, y) in metres, relative to the clamp exit (model.md axes).
    spec : CameraSpec, optional
        The camera (default :data:`DEFAULT_CAMERA`).

    Returns
    -------
    ndarray, shape (..., 2)
        (u, v) in px, sub-pixel (pixel centres at whole numbers).
    """
    spec = _spec(spec)
    xy = validate_array("xy_m (m)", xy_m, shape=(2,), error=CameraError)
    s = spec.px_per_mm * 1e3  # px per metre
    uv = np.empty_like(xy)
    uv[..., 0] = spec.base_u_px + s * xy[..., 0]
    uv[..., 1] = spec.base_v_px - s * xy[..., 1]
    return uv


def pixel_to_world(uv: ArrayLike, spec: CameraSpec | None = None) -> NDArray[np.float64]:
    """Points in the robot plane (m) of pixel coordinates; inverse of :func:`world_to_pixel`.

    Parameters
    ----------
    uv : array_like, shape (..., 2)
        (u, v) in px.
    spec : CameraSpec, optional
        The camera (default :data:`DEFAULT_CAMERA`).

    Returns
    -------
    ndarray, shape (..., 2)
        (x, y) in metres relative to the clamp exit.
    """
    spec = _spec(spec)
    p = validate_array("uv (px)", uv, shape=(2,), error=CameraError)
    s = spec.px_per_mm * 1e3
    xy = np.empty_like(p)
    xy[..., 0] = (p[..., 0] - spec.base_u_px) / s
    xy[..., 1] = (spec.base_v_px - p[..., 1]) / s
    return xy


def camera_matrix(spec: CameraSpec | None = None) -> NDArray[np.float64]:
    """Intrinsic matrix K (3 x 3, px) of the pinhole camera behind the mapping."""
    spec = _spec(spec)
    cx, cy = spec.principal_point
    f = float(spec.focal_px)
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def camera_info(
    spec: CameraSpec | None = None, *, distortion: ArrayLike | None = None
) -> dict[str, Any]:
    """Calibration of the simulated camera, laid out as ``sensor_msgs/CameraInfo``.

    Parameters
    ----------
    spec : CameraSpec, optional
        The camera (default :data:`DEFAULT_CAMERA`).
    distortion : array_like, optional
        plumb_bob coefficients (k1, k2, p1, p2[, k3]) of the simulated lens; use
        ``amscr_ros.rig.camera_effects.distortion_coefficients(effects)`` so that they
        match the lens_distortion effect. Default: no distortion.

    Returns
    -------
    dict
        ``width``, ``height`` (px), ``distortion_model`` ("plumb_bob"), ``d`` (5,),
        ``k`` (3, 3), ``r`` (3, 3, identity), ``p`` (3, 4) = [K | 0]: the field names of
        the message (flatten the matrices row-major to fill it).
    """
    spec = _spec(spec)
    d = np.zeros(5)
    if distortion is not None:
        given = validate_array("distortion (k1, k2, p1, p2[, k3])", distortion, error=CameraError)
        if given.ndim != 1 or given.size not in (4, 5):
            raise CameraError(
                f"distortion must be 4 or 5 plumb_bob coefficients, got shape {given.shape}"
            )
        d[: given.size] = given
    k = camera_matrix(spec)
    return {
        "width": spec.width_px,
        "height": spec.height_px,
        "distortion_model": "plumb_bob",
        "d": d,
        "k": k,
        "r": np.eye(3),
        "p": np.hstack([k, np.zeros((3, 1))]),
    }


# -------------------------------------------------------------------------- shapes
def arc_shape(tip_angle_rad: float, length_m: float = 0.025, n: int = 200) -> NDArray[np.float64]:
    """Centreline of a constant-curvature robot with the given tip angle.

    Parameters
    ----------
    tip_angle_rad : float
        Tip angle, rad (model.md convention; any magnitude, e.g. +-3.5 for +-200 deg).
    length_m : float
        Free length, m, in (0, 1].
    n : int
        Number of points (>= 2), equally spaced in arc length.

    Returns
    -------
    ndarray, shape (n, 2)
        (x, y) in metres from the clamp exit (0, 0) to the tip.
    """
    tip = validate_scalar("tip_angle_rad", tip_angle_rad, unit="rad", error=CameraError)
    length = validate_scalar(
        "length_m", length_m, low=0.0, high=1.0, low_open=True, unit="m", error=CameraError
    )
    n = validate_int("n", n, low=2, high=10**7, error=CameraError)
    s = np.linspace(0.0, length, n)
    th = tip * s / length
    # x = -int sin(th) ds, y = int cos(th) ds in closed form, without the 1/tip singularity.
    x = -s * (th / 2.0) * np.sinc(th / (2.0 * np.pi)) ** 2
    y = s * np.sinc(th / np.pi)
    return np.stack([x, y], axis=-1)


def shape_from_angles(theta_profile: ArrayLike, length_m: float = 0.025) -> NDArray[np.float64]:
    """Polyline of a robot made of equal straight segments with the given absolute angles.

    Parameters
    ----------
    theta_profile : array_like, shape (k,)
        Absolute angle of each segment, rad, from the clamp to the tip (model.md theta_i).
        Sample a smooth profile densely (k in the hundreds) for a smooth robot.
    length_m : float
        Free length, m, in (0, 1].

    Returns
    -------
    ndarray, shape (k + 1, 2)
        The segment ends (x, y) in metres, from the clamp exit (0, 0) to the tip.
    """
    theta = validate_array("theta_profile (rad)", theta_profile, error=CameraError)
    if theta.ndim != 1 or theta.size < 1:
        raise CameraError(
            f"theta_profile must be a 1-D array of at least one angle, got shape {theta.shape}"
        )
    length = validate_scalar(
        "length_m", length_m, low=0.0, high=1.0, low_open=True, unit="m", error=CameraError
    )
    delta = length / theta.size
    steps = delta * np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    return np.vstack([np.zeros((1, 2)), np.cumsum(steps, axis=0)])


def shape_fits(
    shape_xy_m: ArrayLike,
    spec: CameraSpec | None = None,
    *,
    margin_mm: float = 1.0,
    min_gap_mm: float = 2.0,
) -> bool:
    """Whether a centreline can be imaged cleanly.

    That is: inside the frame, clear of the clamp block and never closer to itself than
    ``min_gap_mm`` between the robot's edges.

    Parameters
    ----------
    shape_xy_m : array_like, shape (k, 2)
        Centreline (m) from the clamp exit to the tip, roughly equally spaced.
    spec : CameraSpec, optional
        The camera (default :data:`DEFAULT_CAMERA`).
    margin_mm : float
        Least distance (mm) of the robot's outline from the image border and the clamp block.
    min_gap_mm : float
        Least gap (mm) between two parts of the robot more than 3 widths apart along it.
    """
    spec = _spec(spec)
    pts = validate_array("shape_xy_m (m)", shape_xy_m, shape=(None, 2), error=CameraError) * 1e3
    half_w = 0.5 * spec.robot_width_mm
    uv = world_to_pixel(pts * 1e-3, spec)
    edge = (half_w + margin_mm) * spec.px_per_mm
    if (
        (uv < edge).any()
        or (uv[:, 0] > spec.width_px - 1 - edge).any()
        or (uv[:, 1] > spec.height_px - 1 - edge).any()
    ):
        return False
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    beside_clamp = (np.abs(pts[:, 0]) < 0.5 * spec.clamp_block_width_mm + half_w + margin_mm) & (
        pts[:, 1] < half_w + margin_mm
    )
    if (beside_clamp & (s > 2.0 * margin_mm + half_w)).any():
        return False
    keep = np.unique(np.searchsorted(s, np.arange(0.0, s[-1], 0.25)))
    sub, ss = pts[keep], s[keep]
    dist = np.hypot(sub[:, None, 0] - sub[None, :, 0], sub[:, None, 1] - sub[None, :, 1])
    apart = np.abs(ss[:, None] - ss[None, :]) > 3.0 * spec.robot_width_mm + min_gap_mm
    return bool((dist[apart] >= min_gap_mm + spec.robot_width_mm).all())


def random_smooth_shape(
    rng: np.random.Generator,
    spec: CameraSpec | None = None,
    *,
    max_tip_angle_rad: float = np.radians(200.0),
    length_m: float = 0.025,
    n: int = 1000,
    max_tries: int = 1000,
) -> tuple[NDArray[np.float64], float]:
    """A random smooth robot posture that :func:`shape_fits` the frame (tests, benchmarks).

    The angle profile is ``theta(s) = tip * (u + a u (1 - u) + b u^2 (1 - u))``, u = s/L,
    with ``tip`` uniform in ``[-max_tip_angle_rad, max_tip_angle_rad]`` and a, b uniform
    in [-1, 1]: a cubic, so curvature varies linearly along the robot, as smooth as an
    elastica under a uniform field.

    Returns
    -------
    shape : ndarray, shape (n + 1, 2)
        Centreline (m), from :func:`shape_from_angles` with ``n`` segments.
    tip_angle_rad : float
        The exact tip angle theta(L) of the smooth profile, rad.
    """
    spec = _spec(spec)
    u = (np.arange(n) + 0.5) / n
    for _ in range(max_tries):
        tip = rng.uniform(-max_tip_angle_rad, max_tip_angle_rad)
        a, b = rng.uniform(-1.0, 1.0, 2)
        theta = tip * (u + a * u * (1 - u) + b * u**2 * (1 - u))
        shape = shape_from_angles(theta, length_m)
        if shape_fits(shape, spec):
            return shape, float(tip)
    raise CameraError(f"random_smooth_shape: no posture fits the frame in {max_tries} tries")


# ------------------------------------------------------------------------ renderer
def _interval_coverage(n: int, lo: float, hi: float) -> NDArray[np.float64]:
    """Fraction of each pixel [i - 1/2, i + 1/2], i = 0..n-1, inside [lo, hi]."""
    i = np.arange(n, dtype=np.float64)
    return np.clip(np.minimum(i + 0.5, hi) - np.maximum(i - 0.5, lo), 0.0, 1.0)


@functools.lru_cache(maxsize=8)
def _background(spec: CameraSpec) -> NDArray[np.uint8]:
    """The empty scene: background with the clamp block (cached, read-only)."""
    s = spec.px_per_mm
    half = 0.5 * spec.clamp_block_width_mm * s
    cu = _interval_coverage(spec.width_px, spec.base_u_px - half, spec.base_u_px + half)
    cv = _interval_coverage(
        spec.height_px, spec.base_v_px, spec.base_v_px + spec.clamp_block_length_mm * s
    )
    cover = cv[:, None] * cu[None, :]
    img = spec.background_grey + (spec.clamp_grey - spec.background_grey) * cover
    out = np.round(img).astype(np.uint8)
    out.setflags(write=False)
    return out


def _edge_coverage(
    inside: NDArray[np.float64], normal: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Area of a unit pixel on the inner side of a straight edge.

    ``inside`` is the signed distance (px) from the pixel centre to the edge, positive
    when the centre is inside; ``normal`` (n, 2) the edge normal (any length). The area
    is the distribution function of the pixel's projection on the normal: a trapezoid
    density (sum of two uniform variables of widths |n_u| and |n_v|, n normalized).
    """
    norm = np.hypot(normal[:, 0], normal[:, 1])
    safe = norm > 1e-12
    a = np.where(safe, np.abs(normal[:, 0]) / np.where(safe, norm, 1.0), 1.0)
    b = np.where(safe, np.abs(normal[:, 1]) / np.where(safe, norm, 1.0), 0.0)
    a, b = np.maximum(a, b), np.minimum(a, b)
    t = inside + 0.5 * (a + b)  # position in [0, a + b] across the pixel
    bb = np.maximum(b, 1e-9)
    ramp_in = t * t / (2.0 * a * bb)
    flat = (t - 0.5 * b) / a
    ramp_out = 1.0 - (a + b - t) ** 2 / (2.0 * a * bb)
    cover = np.where(t <= b, ramp_in, np.where(t <= a, flat, ramp_out))
    return np.clip(np.where(t <= 0.0, 0.0, np.where(t >= a + b, 1.0, cover)), 0.0, 1.0)


def _draw_rod(
    image: NDArray[np.uint8], uv: NDArray[np.float64], radius_px: float, grey: int
) -> None:
    """Draw a round-capped rod of radius ``radius_px`` along the polyline ``uv`` in place.

    Each pixel gets the area fraction of the rod, computed from the distance d of its
    centre to the centreline and the edge direction there as the exact coverage of a
    straight edge at distance ``r - d`` (:func:`_edge_coverage`; the edges' curvature,
    at least 1/r, is neglected). The distance is computed only in a band around
    the centreline (found by rasterizing fat and thin polylines with OpenCV); pixels
    well inside the rod are set without computing it.
    """
    h, w = image.shape
    seg = np.hypot(*np.diff(uv, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    n_dense = max(2, int(np.ceil(cum[-1] / _DENSIFY_SPACING_PX)) + 1)
    sd = np.linspace(0.0, cum[-1], n_dense)
    dense = np.stack([np.interp(sd, cum, uv[:, 0]), np.interp(sd, cum, uv[:, 1])], axis=-1)

    pad = radius_px + 3.0
    u_lo = max(0, int(np.floor(dense[:, 0].min() - pad)))
    v_lo = max(0, int(np.floor(dense[:, 1].min() - pad)))
    u_hi = min(w, int(np.ceil(dense[:, 0].max() + pad)) + 1)
    v_hi = min(h, int(np.ceil(dense[:, 1].max() + pad)) + 1)
    if u_lo >= u_hi or v_lo >= v_hi:
        return  # entirely outside the frame
    local = dense - (u_lo, v_lo)
    poly = [np.round((uv - (u_lo, v_lo)) * 16.0).astype(np.int32).reshape(-1, 1, 2)]
    band = np.zeros((v_hi - v_lo, u_hi - u_lo), np.uint8)
    cv2.polylines(band, poly, False, 1, int(np.ceil(2.0 * radius_px + 3.0)), cv2.LINE_8, 4)
    inner_thickness = int(np.floor(2.0 * radius_px - 4.0))
    if inner_thickness >= 1:
        cv2.polylines(band, poly, False, 2, inner_thickness, cv2.LINE_8, 4)

    sub = image[v_lo:v_hi, u_lo:u_hi]
    rv, ru = np.nonzero(band == 1)
    if rv.size:
        tree = cKDTree(local, leafsize=16, balanced_tree=False, compact_nodes=False)
        q = np.stack([ru, rv], axis=-1).astype(np.float64)
        dist, idx = tree.query(q)
        normal = q - local[idx]
        cover = _edge_coverage(radius_px - dist, normal)
        old = sub[rv, ru].astype(np.float64)
        sub[rv, ru] = np.round(old + (grey - old) * cover).astype(np.uint8)
    sub[band == 2] = grey


def render_robot(shape_xy_m: ArrayLike, spec: CameraSpec | None = None) -> NDArray[np.uint8]:
    """Render one camera frame of the robot (ideal: no camera effects).

    Parameters
    ----------
    shape_xy_m : array_like, shape (k, 2), k >= 2
        Centreline points (x, y) in metres from the clamp exit (0, 0) to the tip
        (model.md axes), e.g. :func:`arc_shape` or :func:`shape_from_angles`. Parts
        outside the frame are cut off.
    spec : CameraSpec, optional
        The camera (default :data:`DEFAULT_CAMERA`).

    Returns
    -------
    ndarray of uint8, shape (height_px, width_px)
        The mono8 frame: background, clamp block, the clamped part and the free robot.

    Raises
    ------
    CameraError
        Non-finite or badly shaped points, or a first point not at the clamp exit.
    """
    spec = _spec(spec)
    pts = validate_array("shape_xy_m (m)", shape_xy_m, shape=(None, 2), error=CameraError)
    if pts.ndim != 2 or pts.shape[0] < 2:
        raise CameraError(f"shape_xy_m must have shape (k, 2) with k >= 2, got {pts.shape}")
    if np.hypot(*pts[0]) > SHAPE_START_TOLERANCE_M:
        raise CameraError(
            "shape_xy_m must start at the clamp exit (0, 0) "
            f"within {SHAPE_START_TOLERANCE_M:g} m, "
            f"got ({pts[0, 0]:g}, {pts[0, 1]:g}) m"
        )
    image = _background(spec).copy()
    clamped = np.array([[0.0, -spec.clamp_length_mm * 1e-3]])
    uv = world_to_pixel(np.vstack([clamped, pts]), spec)
    _draw_rod(image, uv, 0.5 * spec.robot_width_mm * spec.px_per_mm, spec.robot_grey)
    return image
