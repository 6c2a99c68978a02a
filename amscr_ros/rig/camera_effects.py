"""Camera effects of the simulated rig: what a real camera adds to an ideal frame.

Each effect is a frozen dataclass registered with :func:`register_effect` under the
group ``"camera"``; its fields are its parameters (all with defaults, validated in
``__post_init__`` with a :class:`~amscr_ros.rig.errors.SceneError` that names the
parameter and the allowed range). A scene names the ones it wants::

    effects:
      camera:
        sensor_noise: {sigma: 3.0}
        lens_distortion: {k1: -0.15}

Every effect has ``apply(image, rng, t, *, camera=None) -> ndarray | None``: ``image`` is
a mono8 frame (H, W), ``rng`` the effect's random stream, ``t`` the frame time (s; the
shipped effects are static and ignore it), ``camera`` the :class:`CameraSpec` that
rendered the frame (default :data:`DEFAULT_CAMERA`; the effects that place things in mm
or use the intrinsics need it). ``apply`` returns a new frame and never changes its
input; None means the frame was dropped.

:func:`apply_camera_effects` runs a set of effects in the fixed physical order
:data:`CAMERA_EFFECT_ORDER`, whatever order they are given in: the occluder first (it is
an object in the scene), then the optics (motion blur, defocus, lens distortion), the
illumination (uneven lighting, then glare), the sensor noise, and the frame drop last.
Only the effects given are run, so an empty list returns the frame untouched.

Directions and positions follow the image geometry of :mod:`amscr_ros.rig.camera`:
positions in mm are world coordinates (clamp exit at the origin), angles are measured
from +y (up in the image), counter-clockwise positive, as in model.md.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from amscr_ros.rig.camera import (
    DEFAULT_CAMERA,
    CameraError,
    CameraSpec,
    camera_matrix,
    world_to_pixel,
)
from amscr_ros.rig.scene import check_number, check_parameter, register_effect
from amscr_ros.vision.cv_compat import undistort_pixels

__all__ = [
    "BACKGROUND_KINDS",
    "CAMERA_EFFECT_ORDER",
    "RENDER_EFFECTS",
    "Background",
    "CameraPose",
    "Lighting",
    "Rod",
    "DefocusBlur",
    "DroppedFrames",
    "Glare",
    "Jpeg",
    "LensDistortion",
    "MotionBlur",
    "Occluder",
    "SensorNoise",
    "UnevenLighting",
    "apply_camera_effects",
    "distortion_coefficients",
]

CAMERA_EFFECT_ORDER: tuple[str, ...] = (
    "occluder",
    "motion_blur",
    "defocus_blur",
    "lens_distortion",
    "uneven_lighting",
    "glare",
    "sensor_noise",
    "jpeg",
    "dropped_frames",
)
"""The order in which :func:`apply_camera_effects` runs the camera effects (physical order)."""


def _camera(camera: CameraSpec | None) -> CameraSpec:
    if camera is None:
        return DEFAULT_CAMERA
    if not isinstance(camera, CameraSpec):
        raise CameraError(f"camera must be a CameraSpec, got {type(camera).__name__}")
    return camera


def _to_uint8(img: NDArray[np.floating]) -> NDArray[np.uint8]:
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _per_pixel(values: NDArray[np.float32], image: NDArray[np.uint8]) -> NDArray[np.float32]:
    """A (H, W) map shaped to broadcast over ``image`` (mono (H, W) or colour (H, W, 3))."""
    return values[:, :, None] if image.ndim == 3 else values


# ------------------------------------------------------------------------- sensor
@register_effect("camera", "sensor_noise")
@dataclass(frozen=True)
class SensorNoise:
    """Additive Gaussian sensor noise, independent per pixel and frame.

    Parameters
    ----------
    sigma : float
        Standard deviation, grey levels, in [0, 100].
    """

    sigma: float = 2.0

    def __post_init__(self) -> None:
        check_number(self, "sigma", low=0.0, high=100.0, unit="grey levels")

    def apply(
        self,
        image: NDArray[np.uint8],
        rng: np.random.Generator,
        t: float,
        *,
        camera: CameraSpec | None = None,
    ) -> NDArray[np.uint8]:
        """The frame plus noise, clipped to 0..255 (see the module docstring)."""
        noise = rng.standard_normal(image.shape, dtype=np.float32)
        if self.sigma == 0.0:
            return image.copy()
        return _to_uint8(image.astype(np.float32) + np.float32(self.sigma) * noise)


@register_effect("camera", "jpeg")
@dataclass(frozen=True)
class Jpeg:
    """JPEG compression of the frame (a camera or a recorder that stores JPEG).

    Parameters
    ----------
    quality : int
        JPEG quality, 1..100 (OpenCV's ``IMWRITE_JPEG_QUALITY``; 95 is OpenCV's default,
        webcams often stream at 50..80).
    """

    quality: int = 75

    def __post_init__(self) -> None:
        check_parameter(
            self,
            "quality",
            isinstance(self.quality, (int, np.integer))
            and not isinstance(self.quality, bool)
            and 1 <= self.quality <= 100,
            "a whole number in [1, 100]",
        )

    def apply(
        self,
        image: NDArray[np.uint8],
        rng: np.random.Generator,
        t: float,
        *,
        camera: CameraSpec | None = None,
    ) -> NDArray[np.uint8]:
        """The frame encoded as JPEG and decoded again (mono or colour)."""
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(self.quality)])
        if not ok:  # pragma: no cover - OpenCV encodes any uint8 frame
            raise CameraError(f"JPEG encoding failed for a frame of shape {image.shape}")
        flag = cv2.IMREAD_COLOR if image.ndim == 3 else cv2.IMREAD_GRAYSCALE
        out = cv2.imdecode(buf, flag)
        return np.asarray(out, dtype=np.uint8)


@register_effect("camera", "dropped_frames")
@dataclass(frozen=True)
class DroppedFrames:
    """Frames lost on the way (USB, driver): each frame is dropped with a probability.

    Parameters
    ----------
    probability : float
        Probability that a frame is dropped, in [0, 1].
    """

    probability: float = 0.05

    def __post_init__(self) -> None:
        check_number(self, "probability", low=0.0, high=1.0)

    def apply(
        self,
        image: NDArray[np.uint8],
        rng: np.random.Generator,
        t: float,
        *,
        camera: CameraSpec | None = None,
    ) -> NDArray[np.uint8] | None:
        """None (dropped) with the given probability, else a copy of the frame."""
        return None if rng.random() < self.probability else image.copy()


# ------------------------------------------------------------------------- optics
@functools.lru_cache(maxsize=16)
def _disc_kernel(radius_px: float) -> NDArray[np.float32]:
    """Normalized pillbox of the given radius, anti-aliased by 8 x 8 supersampling."""
    half = int(math.ceil(radius_px))
    ss = 8
    grid = (np.arange(-half * ss, (half + 1) * ss) + 0.5) / ss - 0.5
    inside = (grid[:, None] ** 2 + grid[None, :] ** 2) <= radius_px**2
    k = inside.reshape(2 * half + 1, ss, 2 * half + 1, ss).mean(axis=(1, 3))
    if k.sum() == 0.0:
        k[half, half] = 1.0
    return (k / k.sum()).astype(np.float32)


@register_effect("camera", "defocus_blur")
@dataclass(frozen=True)
class DefocusBlur:
    """Defocus: convolution with a uniform disc (pillbox), the geometric-optics blur.

    Parameters
    ----------
    radius_px : float
        Radius of the blur disc, px, in [0, 50].
    """

    radius_px: float = 1.5

    def __post_init__(self) -> None:
        check_number(self, "radius_px", low=0.0, high=50.0, unit="px")

    def apply(
        self,
        image: NDArray[np.uint8],
        rng: np.random.Generator,
        t: float,
        *,
        camera: CameraSpec | None = None,
    ) -> NDArray[np.uint8]:
        """The blurred frame (borders replicated)."""
        if self.radius_px == 0.0:
            return image.copy()
        blurred = cv2.filter2D(
            image, -1, _disc_kernel(float(self.radius_px)), borderType=cv2.BORDER_REPLICATE
        )
        return cast(NDArray[np.uint8], blurred)  # ddepth -1: the input's dtype


@functools.lru_cache(maxsize=16)
def _line_kernel(length_px: float, angle_deg: float) -> NDArray[np.float32]:
    """Normalized centred line of the given length along the model angle, bilinear splat."""
    half = int(math.ceil(length_px / 2.0)) + 1
    size = 2 * half + 1
    k = np.zeros((size, size), np.float64)
    a = math.radians(angle_deg)
    du, dv = -math.sin(a), -math.cos(a)  # image direction of the model angle
    n = max(2, int(math.ceil(length_px * 8)) + 1)
    s = np.linspace(-length_px / 2.0, length_px / 2.0, n)
    u = half + s * du
    v = half + s * dv
    u0 = np.floor(u).astype(int)
    v0 = np.floor(v).astype(int)
    fu = u - u0
    fv = v - v0
    for du_i, dv_i, w in (
        (0, 0, (1 - fu) * (1 - fv)),
        (1, 0, fu * (1 - fv)),
        (0, 1, (1 - fu) * fv),
        (1, 1, fu * fv),
    ):
        np.add.at(k, (v0 + dv_i, u0 + du_i), w)
    return (k / k.sum()).astype(np.float32)


@register_effect("camera", "motion_blur")
@dataclass(frozen=True)
class MotionBlur:
    """Linear motion blur: the scene moves by ``length_px`` during the exposure.

    Parameters
    ----------
    length_px : float
        Length of the blur streak, px, in [0, 200].
    angle_deg : float
        Direction of the streak, deg from +y (up in the image), counter-clockwise
        positive (model.md); any finite value (a streak and its reverse are the same).
    """

    length_px: float = 5.0
    angle_deg: float = 0.0

    def __post_init__(self) -> None:
        check_number(self, "length_px", low=0.0, high=200.0, unit="px")
        check_number(self, "angle_deg", unit="deg")

    def apply(
        self,
        image: NDArray[np.uint8],
        rng: np.random.Generator,
        t: float,
        *,
        camera: CameraSpec | None = None,
    ) -> NDArray[np.uint8]:
        """The blurred frame (borders replicated)."""
        if self.length_px == 0.0:
            return image.copy()
        kernel = _line_kernel(float(self.length_px), float(self.angle_deg) % 180.0)
        blurred = cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REPLICATE)
        return cast(NDArray[np.uint8], blurred)  # ddepth -1: the input's dtype


@register_effect("camera", "lens_distortion")
@dataclass(frozen=True)
class LensDistortion:
    """Radial and tangential lens distortion (OpenCV / ROS ``plumb_bob`` model).

    The ideal frame is what an undistorted pinhole camera (:func:`camera_matrix`) would
    see; the output is what the distorted lens shows: the pixel whose normalized
    coordinates are ``distort(p)`` gets the ideal image's value at ``p``. Report the
    same coefficients in CameraInfo with :func:`distortion_coefficients`, so that
    ``cv2.undistortPoints`` with them recovers the ideal pixel positions.

    Parameters
    ----------
    k1, k2, k3 : float
        Radial coefficients, each in [-1, 1].
    p1, p2 : float
        Tangential coefficients, each in [-0.1, 0.1].

    The radial mapping must stay monotonic out to the corners of the default camera
    (normalized radius 0.5); a coefficient set that folds the image is rejected.
    """

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k3"):
            check_number(self, name, low=-1.0, high=1.0)
        for name in ("p1", "p2"):
            check_number(self, name, low=-0.1, high=0.1)
        r = np.linspace(0.0, _corner_radius(DEFAULT_CAMERA), 64)
        r2 = r * r
        slope = 1.0 + 3.0 * self.k1 * r2 + 5.0 * self.k2 * r2**2 + 7.0 * self.k3 * r2**3
        check_parameter(
            self,
            "k1",
            bool(np.all(slope > 0.2)),
            "k1, k2, k3 that keep the radial mapping monotonic over the image",
        )

    @property
    def coefficients(self) -> NDArray[np.float64]:
        """(k1, k2, p1, p2, k3): the plumb_bob D vector."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3], dtype=np.float64)

    def apply(
        self,
        image: NDArray[np.uint8],
        rng: np.random.Generator,
        t: float,
        *,
        camera: CameraSpec | None = None,
    ) -> NDArray[np.uint8]:
        """The distorted frame (bilinear resampling, borders replicated)."""
        camera = _camera(camera)
        if not np.any(self.coefficients):
            return image.copy()
        map1, map2 = _distortion_maps(camera, tuple(self.coefficients.tolist()), image.shape)
        out = cv2.remap(image, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return cast(NDArray[np.uint8], out)  # remap keeps the source's dtype


def _corner_radius(camera: CameraSpec) -> float:
    cx, cy = camera.principal_point
    return math.hypot(cx + 0.5, cy + 0.5) / camera.focal_px


@functools.lru_cache(maxsize=4)
def _distortion_maps(
    camera: CameraSpec, coeffs: tuple[float, ...], shape: tuple[int, ...]
) -> tuple[Any, Any]:
    """Remap tables: for each distorted pixel, where it lies in the ideal image."""
    h, w = shape[:2]
    k = camera_matrix(camera)
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.stack([uu.ravel(), vv.ravel()], axis=-1)
    ideal = undistort_pixels(pts, k, coeffs).reshape(h, w, 2)
    map_x = ideal[..., 0].astype(np.float32)
    map_y = ideal[..., 1].astype(np.float32)
    return cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)


def distortion_coefficients(effects: object) -> NDArray[np.float64]:
    """The plumb_bob D (k1, k2, p1, p2, k3) that CameraInfo must report for these effects.

    Parameters
    ----------
    effects : LensDistortion, iterable of effects, mapping name -> effect, or None
        A lens_distortion effect, or the camera effects of a scene (e.g.
        ``scene.effects_in("camera")``).

    Returns
    -------
    ndarray, shape (5,)
        The lens_distortion effect's coefficients, zeros if there is none.
    """
    found = [e for e in _effect_list(effects) if isinstance(e, LensDistortion)]
    if len(found) > 1:
        raise CameraError(f"effects: at most one lens_distortion effect, got {len(found)}")
    return found[0].coefficients if found else np.zeros(5)


# ------------------------------------------------------------------- illumination
@functools.lru_cache(maxsize=8)
def _lighting_gain(effect: UnevenLighting, shape: tuple[int, int]) -> NDArray[np.float32]:
    h, w = shape
    cu, cv = (w - 1) / 2.0, (h - 1) / 2.0
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    a = math.radians(effect.gradient_angle_deg)
    du, dv = -math.sin(a), -math.cos(a)
    proj = (uu - cu) * du + (vv - cv) * dv
    corners = np.abs(np.array([cu * du + cv * dv, cu * du - cv * dv]))
    proj /= 2.0 * max(float(corners.max()), 1e-9)  # in [-1/2, 1/2] over the frame
    rho2 = ((uu - cu) ** 2 + (vv - cv) ** 2) / (cu**2 + cv**2)
    gain = (1.0 + effect.gradient * proj) * (1.0 - effect.vignette * rho2)
    return gain.astype(np.float32)


@register_effect("camera", "uneven_lighting")
@dataclass(frozen=True)
class UnevenLighting:
    """Uneven backlight and vignetting: a smooth multiplicative gain over the frame.

    ``gain = (1 + gradient * p) * (1 - vignette * rho^2)``, with p in [-1/2, 1/2] the
    position along ``gradient_angle_deg`` across the frame and rho the distance from the
    image centre relative to the half diagonal (1 in the corners).

    Parameters
    ----------
    gradient : float
        Relative brightness difference across the frame, in [0, 1.9].
    gradient_angle_deg : float
        Direction in which the light gets brighter, deg from +y (up in the image),
        counter-clockwise positive.
    vignette : float
        Relative darkening in the corners, in [0, 0.9].
    """

    gradient: float = 0.3
    gradient_angle_deg: float = 0.0
    vignette: float = 0.3

    def __post_init__(self) -> None:
        check_number(self, "gradient", low=0.0, high=1.9)
        check_number(self, "gradient_angle_deg", unit="deg")
        check_number(self, "vignette", low=0.0, high=0.9)

    def apply(
        self,
        image: NDArray[np.uint8],
        rng: np.random.Generator,
        t: float,
        *,
        camera: CameraSpec | None = None,
    ) -> NDArray[np.uint8]:
        """The frame times the gain, clipped to 0..255."""
        gain = _lighting_gain(self, image.shape[:2])
        return _to_uint8(image.astype(np.float32) * _per_pixel(gain, image))


@functools.lru_cache(maxsize=8)
def _glare_spot(effect: Glare, camera: CameraSpec, shape: tuple[int, int]) -> NDArray[np.float32]:
    h, w = shape
    u, v = world_to_pixel(np.array([effect.x_mm, effect.y_mm]) * 1e-3, camera)
    sigma = effect.radius_mm * camera.px_per_mm
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    spot = effect.intensity * np.exp(-0.5 * ((uu - u) ** 2 + (vv - v) ** 2) / sigma**2)
    return spot.astype(np.float32)


@register_effect("camera", "glare")
@dataclass(frozen=True)
class Glare:
    """A bright spot (a reflection of the light source): an added Gaussian blob.

    Parameters
    ----------
    x_mm, y_mm : float
        Centre of the spot in the robot plane, mm (clamp exit at the origin).
    radius_mm : float
        Standard deviation of the Gaussian, mm, in (0, 200].
    intensity : float
        Peak brightness added, grey levels, in [0, 255] (the result saturates at 255).
    """

    x_mm: float = 5.0
    y_mm: float = 15.0
    radius_mm: float = 3.0
    intensity: float = 120.0

    def __post_init__(self) -> None:
        check_number(self, "x_mm", low=-1e4, high=1e4, unit="mm")
        check_number(self, "y_mm", low=-1e4, high=1e4, unit="mm")
        check_number(self, "radius_mm", low=0.0, high=200.0, low_open=True, unit="mm")
        check_number(self, "intensity", low=0.0, high=255.0, unit="grey levels")

    def apply(
        self,
        image: NDArray[np.uint8],
        rng: np.random.Generator,
        t: float,
        *,
        camera: CameraSpec | None = None,
    ) -> NDArray[np.uint8]:
        """The frame plus the spot, clipped to 255."""
        spot = _glare_spot(self, _camera(camera), image.shape[:2])
        return _to_uint8(image.astype(np.float32) + _per_pixel(spot, image))


# -------------------------------------------------------------------------- scene
@functools.lru_cache(maxsize=8)
def _occluder_cover(
    effect: Occluder, camera: CameraSpec, shape: tuple[int, int]
) -> NDArray[np.float32]:
    h, w = shape
    u, v = world_to_pixel(np.array([effect.x_mm, effect.y_mm]) * 1e-3, camera)
    a = 0.5 * effect.width_mm * camera.px_per_mm
    b = 0.5 * effect.height_mm * camera.px_per_mm
    if effect.shape == "rect":
        i = np.arange(w, dtype=np.float64)
        j = np.arange(h, dtype=np.float64)
        cu = np.clip(np.minimum(i + 0.5, u + a) - np.maximum(i - 0.5, u - a), 0.0, 1.0)
        cv = np.clip(np.minimum(j + 0.5, v + b) - np.maximum(j - 0.5, v - b), 0.0, 1.0)
        return (cv[:, None] * cu[None, :]).astype(np.float32)
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    dx, dy = uu - u, vv - v
    k = np.sqrt((dx / a) ** 2 + (dy / b) ** 2)
    # distance to the boundary along the ray from the centre (exact for a circle)
    outside = np.hypot(dx, dy) * (1.0 - 1.0 / np.maximum(k, 1e-12))
    return np.clip(0.5 - outside, 0.0, 1.0).astype(np.float32)


@register_effect("camera", "occluder")
@dataclass(frozen=True)
class Occluder:
    """An opaque object between the camera and the robot (a tool, a cable, a clamp screw).

    Parameters
    ----------
    shape : {"rect", "disc"}
        An axis-aligned rectangle, or an ellipse ("disc": a circle when width_mm ==
        height_mm).
    x_mm, y_mm : float
        Centre in the robot plane, mm (clamp exit at the origin).
    width_mm, height_mm : float
        Extent along x and along y (the diameters of a disc), mm, in (0, 1000].
    grey : float
        Grey level of the object, 0..255 (e.g. the background level to hide the robot
        without a visible edge, or dark for a tool).
    """

    shape: Literal["rect", "disc"] = "rect"
    x_mm: float = 0.0
    y_mm: float = 24.0
    width_mm: float = 8.0
    height_mm: float = 8.0
    grey: float = 220.0

    def __post_init__(self) -> None:
        check_parameter(self, "shape", self.shape in ("rect", "disc"), "'rect' or 'disc'")
        check_number(self, "x_mm", low=-1e4, high=1e4, unit="mm")
        check_number(self, "y_mm", low=-1e4, high=1e4, unit="mm")
        check_number(self, "width_mm", low=0.0, high=1000.0, low_open=True, unit="mm")
        check_number(self, "height_mm", low=0.0, high=1000.0, low_open=True, unit="mm")
        check_number(self, "grey", low=0.0, high=255.0, unit="grey levels")

    def apply(
        self,
        image: NDArray[np.uint8],
        rng: np.random.Generator,
        t: float,
        *,
        camera: CameraSpec | None = None,
    ) -> NDArray[np.uint8]:
        """The frame with the object drawn over it (anti-aliased edges)."""
        cover = _per_pixel(_occluder_cover(self, _camera(camera), image.shape[:2]), image)
        img = image.astype(np.float32)
        return _to_uint8(img + (np.float32(self.grey) - img) * cover)


# ------------------------------------------------------------------ render stage
RENDER_EFFECTS: tuple[str, ...] = ("camera_pose", "rod", "background", "lighting")
"""Camera effects that change how the scene is drawn, not the drawn frame.

:func:`amscr_ros.rig.camera_scene.render_frame` draws the scene with them (pixel by
pixel, through the camera pose and the lens), then runs the other effects in
:data:`CAMERA_EFFECT_ORDER`; :func:`apply_camera_effects` refuses them.
"""


def _check_colour(effect: object, param: str, *, optional: bool = False) -> None:
    value = getattr(effect, param)
    if optional and value is None:
        return
    ok = isinstance(value, (tuple, list)) and len(value) == 3
    ok = ok and all(
        isinstance(c, (int, float, np.integer, np.floating))
        and not isinstance(c, bool)
        and 0.0 <= float(c) <= 1.0
        for c in value
    )
    check_parameter(effect, param, ok, "three reflectances [b, g, r], each in [0, 1]")
    object.__setattr__(effect, param, tuple(float(c) for c in value))


@register_effect("camera", "camera_pose")
@dataclass(frozen=True)
class CameraPose:
    """The camera turned away from the ideal top view (render stage).

    The ideal camera of :class:`~amscr_ros.rig.camera.CameraSpec` looks straight down;
    this one is rotated about its optical centre: first tilted by ``tilt_deg`` about the
    image axis at ``tilt_axis_deg`` (0: the image's horizontal axis, so the top of the
    image moves away), then rolled by ``roll_deg`` about its optical axis (positive: the
    camera turns counter-clockwise seen from above, so the scene turns clockwise in the
    image and the straight robot points to the right of up). The jig plane then maps to
    the image by a homography (:func:`amscr_ros.rig.camera_scene.plane_to_image`).

    Parameters
    ----------
    roll_deg : float
        Rotation about the optical axis, deg, in [-45, 45].
    tilt_deg : float
        Tilt of the optical axis away from the vertical, deg, in [0, 30].
    tilt_axis_deg : float
        Direction of the tilt axis in the image, deg from the horizontal, any value.
    """

    roll_deg: float = 0.0
    tilt_deg: float = 0.0
    tilt_axis_deg: float = 0.0

    def __post_init__(self) -> None:
        check_number(self, "roll_deg", low=-45.0, high=45.0, unit="deg")
        check_number(self, "tilt_deg", low=0.0, high=30.0, unit="deg")
        check_number(self, "tilt_axis_deg", unit="deg")


@register_effect("camera", "rod")
@dataclass(frozen=True)
class Rod:
    """How the rod looks (render stage): its free end, its colour and its cross-section.

    Parameters
    ----------
    end : {"round", "flat", "oblique"}
        The free end: a half-disc beyond the end of the centreline (``round``), cut
        square at the end of the centreline (``flat``), or cut at ``cut_deg`` from square
        (``oblique``, a cut by hand).
    cut_deg : float
        Angle of an oblique cut from the square one, deg, in [-60, 60]; positive: the
        rod's left side (its counter-clockwise normal) is the longer one.
    colour : tuple of 3 floats
        Reflectance [b, g, r] of the rod under front light, each in [0, 1] (the NdFeB
        silicone rod is near black: 0.08).
    transmittance : float
        Fraction of a backlight that passes the rod, in [0, 1).
    edge_radius : float
        Radius of the rounded long edges of the rod's top face, as a fraction of its
        half width, in [0, 1] (they shade and catch highlights under front light).
    height_mm : float
        Out-of-plane thickness of the rod, mm, in (0, 20] (the length of its shadow).
    """

    end: Literal["round", "flat", "oblique"] = "round"
    cut_deg: float = 20.0
    colour: tuple[float, float, float] = (0.08, 0.08, 0.08)
    transmittance: float = 0.05
    edge_radius: float = 0.3
    height_mm: float = 3.0

    def __post_init__(self) -> None:
        check_parameter(
            self, "end", self.end in ("round", "flat", "oblique"), "'round', 'flat' or 'oblique'"
        )
        check_number(self, "cut_deg", low=-60.0, high=60.0, unit="deg")
        _check_colour(self, "colour")
        check_number(self, "transmittance", low=0.0, high=1.0, high_open=True)
        check_number(self, "edge_radius", low=0.0, high=1.0)
        check_number(self, "height_mm", low=0.0, high=20.0, low_open=True, unit="mm")


BACKGROUND_KINDS: tuple[str, ...] = (
    "plain",
    "paper",
    "graph_paper",
    "cutting_mat",
    "cloth",
    "checkerboard",
)
"""The backgrounds :class:`Background` draws."""


@register_effect("camera", "background")
@dataclass(frozen=True)
class Background:
    """What lies under the robot (render stage): a sheet in the jig plane.

    ``plain``: a uniform sheet (``colour``); ``paper``: white paper with its fibre
    texture; ``graph_paper``: paper with thin lines every ``pitch_mm`` and thicker ones
    every 10 pitches; ``cutting_mat``: a green self-healing mat with light lines every
    10 mm, thin ones every 5 mm and its grain; ``cloth``: a dark fabric with a coarse
    weave; ``checkerboard``: a calibration board (``board_cols`` x ``board_rows`` inner
    corners, squares ``pitch_mm`` wide) printed on paper, centred at the offset. Under a
    backlight the sheet is a diffuser: its lines block light.

    Parameters
    ----------
    kind : str
        One of :data:`BACKGROUND_KINDS`.
    colour : tuple of 3 floats or None
        Reflectance [b, g, r] of the sheet, each in [0, 1]; None: the kind's own
        (white paper 0.9, green mat, near-black cloth).
    texture : float
        Relative amplitude of the sheet's grain, in [0, 0.5].
    pitch_mm : float
        Line spacing of graph paper, mm, in [0.5, 50].
    line_width_mm : float
        Width of graph paper's thin lines, mm, in [0.01, 2] (major lines: 2.5 times).
    line_strength : float
        How much a line darkens the sheet (0: invisible, 1: black), in [0, 1].
    angle_deg : float
        Orientation of the sheet's lines, deg (model angles), any value.
    offset_x_mm, offset_y_mm : float
        Position of the sheet (its line grid), mm, in [-1000, 1000].
    seed : int
        Seed of the grain, 0..2**32-1.
    board_cols, board_rows : int
        Inner corners of a checkerboard, 2..50.
    """

    kind: str = "paper"
    colour: tuple[float, float, float] | None = None
    texture: float = 0.04
    pitch_mm: float = 1.0
    line_width_mm: float = 0.1
    line_strength: float = 0.35
    angle_deg: float = 0.0
    offset_x_mm: float = 0.0
    offset_y_mm: float = 0.0
    seed: int = 0
    board_cols: int = 9
    board_rows: int = 6

    def __post_init__(self) -> None:
        check_parameter(
            self, "kind", self.kind in BACKGROUND_KINDS, "one of " + ", ".join(BACKGROUND_KINDS)
        )
        for name in ("board_cols", "board_rows"):
            value = getattr(self, name)
            check_parameter(
                self,
                name,
                bool(
                    isinstance(value, (int, np.integer))
                    and not isinstance(value, bool)
                    and 2 <= value <= 50
                ),
                "a whole number in [2, 50]",
            )
        _check_colour(self, "colour", optional=True)
        check_number(self, "texture", low=0.0, high=0.5)
        check_number(self, "pitch_mm", low=0.5, high=50.0, unit="mm")
        check_number(self, "line_width_mm", low=0.01, high=2.0, unit="mm")
        check_number(self, "line_strength", low=0.0, high=1.0)
        check_number(self, "angle_deg", unit="deg")
        check_number(self, "offset_x_mm", low=-1000.0, high=1000.0, unit="mm")
        check_number(self, "offset_y_mm", low=-1000.0, high=1000.0, unit="mm")
        check_parameter(
            self,
            "seed",
            isinstance(self.seed, (int, np.integer))
            and not isinstance(self.seed, bool)
            and 0 <= self.seed < 2**32,
            "a whole number in [0, 2**32)",
        )


@register_effect("camera", "lighting")
@dataclass(frozen=True)
class Lighting:
    """Where the light comes from (render stage).

    ``back``: a light panel under a diffusing sheet; the rod and the clamp are dark
    silhouettes (their transmittance). ``front``: a lamp above the jig at
    ``elevation_deg`` and ``azimuth_deg``; every surface reflects ``level`` times its
    reflectance times (``ambient`` + the direct light's cosine), the rod's rounded edges
    shade, its top catches a Blinn-Phong highlight (``specular``, ``shininess``), and
    the rod casts a soft shadow (its height, ``shadow_softness_mm``) on the sheet.

    Parameters
    ----------
    mode : {"back", "front"}
        Backlit silhouettes or front light.
    level : float
        Grey level of a white surface in full light (or of the bare backlight), in
        (0, 255].
    elevation_deg : float
        Elevation of the lamp above the jig plane, deg, in [5, 90].
    azimuth_deg : float
        Direction of the lamp seen from the robot, deg from +y, counter-clockwise.
    ambient : float
        Fraction of the light that is diffuse (reaches shadows), in [0, 1].
    specular : float
        Peak grey levels added by the rod's highlight, in [0, 255].
    shininess : float
        Blinn-Phong exponent of the highlight, in [1, 1000] (larger: a narrower line).
    shadow_softness_mm : float
        Blur of the shadow's edge (the lamp's size), mm, in [0, 20].
    """

    mode: Literal["back", "front"] = "back"
    level: float = 220.0
    elevation_deg: float = 60.0
    azimuth_deg: float = 30.0
    ambient: float = 0.4
    specular: float = 0.0
    shininess: float = 40.0
    shadow_softness_mm: float = 0.3

    def __post_init__(self) -> None:
        check_parameter(self, "mode", self.mode in ("back", "front"), "'back' or 'front'")
        check_number(self, "level", low=0.0, high=255.0, low_open=True, unit="grey levels")
        check_number(self, "elevation_deg", low=5.0, high=90.0, unit="deg")
        check_number(self, "azimuth_deg", unit="deg")
        check_number(self, "ambient", low=0.0, high=1.0)
        check_number(self, "specular", low=0.0, high=255.0, unit="grey levels")
        check_number(self, "shininess", low=1.0, high=1000.0)
        check_number(self, "shadow_softness_mm", low=0.0, high=20.0, unit="mm")


# ----------------------------------------------------------------------- pipeline
def _effect_list(effects: object) -> list[Any]:
    if effects is None:
        return []
    if isinstance(effects, Mapping):
        return list(effects.values())
    if hasattr(effects, "apply") and hasattr(effects, "effect_name"):
        return [effects]
    if isinstance(effects, Iterable) and not isinstance(effects, (str, bytes)):
        return list(effects)
    raise CameraError(
        f"effects must be a camera effect, a sequence or a mapping of them, got {effects!r}"
    )


def apply_camera_effects(
    image: NDArray[np.uint8],
    effects: object,
    rng: np.random.Generator,
    t: float,
    *,
    camera: CameraSpec | None = None,
) -> NDArray[np.uint8] | None:
    """Run camera effects on a frame in the physical order :data:`CAMERA_EFFECT_ORDER`.

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W)
        The ideal frame (e.g. from :func:`~amscr_ros.rig.camera.render_robot`); not changed.
    effects : sequence of camera effects, or mapping name -> effect
        The effects to run (e.g. ``scene.effects_in("camera")``); only these are run.
    rng : numpy.random.Generator
        The camera's random stream (noise, drops).
    t : float
        Frame time, s.
    camera : CameraSpec, optional
        The camera that rendered the frame (default :data:`DEFAULT_CAMERA`).

    Returns
    -------
    ndarray of uint8, shape (H, W), or None
        The processed frame (the input itself when there are no effects), or None if
        the frame was dropped.

    Raises
    ------
    CameraError
        An image that is not a 2-D uint8 array, or an object that is not a camera effect.
    """
    if (
        not isinstance(image, np.ndarray)
        or image.dtype != np.uint8
        or not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3))
    ):
        got = (
            f"{image.dtype} array of shape {image.shape}"
            if isinstance(image, np.ndarray)
            else type(image).__name__
        )
        raise CameraError(
            f"image must be a uint8 array (H, W) (mono8) or (H, W, 3) (bgr8), got {got}"
        )
    chain = _effect_list(effects)
    for effect in chain:
        if getattr(effect, "effect_name", None) in RENDER_EFFECTS:
            raise CameraError(
                f"camera effect {effect.effect_name} changes how the scene is drawn: render "
                "the frame with amscr_ros.rig.camera_scene.render_frame, which applies it"
            )
        if (
            getattr(effect, "effect_group", None) != "camera"
            or getattr(effect, "effect_name", None) not in CAMERA_EFFECT_ORDER
        ):
            raise CameraError(
                f"not a camera effect: {effect!r}; "
                f"known camera effects: {', '.join(CAMERA_EFFECT_ORDER)}"
            )
    if not chain:
        return image
    camera = _camera(camera)
    chain.sort(key=lambda e: CAMERA_EFFECT_ORDER.index(e.effect_name))
    out: NDArray[np.uint8] | None = image
    for effect in chain:
        out = effect.apply(out, rng, t, camera=camera)
        if out is None:
            return None
    return out
