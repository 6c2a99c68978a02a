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
    "CAMERA_EFFECT_ORDER",
    "DefocusBlur",
    "DroppedFrames",
    "Glare",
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
        return _to_uint8(image.astype(np.float32) * gain)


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
        return _to_uint8(image.astype(np.float32) + spot)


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
        cover = _occluder_cover(self, _camera(camera), image.shape[:2])
        img = image.astype(np.float32)
        return _to_uint8(img + (np.float32(self.grey) - img) * cover)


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
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 2:
        got = (
            f"{image.dtype} array of shape {image.shape}"
            if isinstance(image, np.ndarray)
            else type(image).__name__
        )
        raise CameraError(f"image must be a 2-D uint8 array (mono8), got {got}")
    chain = _effect_list(effects)
    for effect in chain:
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
