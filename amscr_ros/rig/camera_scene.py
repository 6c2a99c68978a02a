"""The lab renderer: a physically drawn frame of the jig, pixel by pixel.

:func:`render_frame` is what a camera of the simulated rig sees: the scene drawn with
the render-stage camera effects of :data:`~amscr_ros.rig.camera_effects.RENDER_EFFECTS`
(the camera's pose, the rod's end, colour and cross-section, the background sheet, the
lighting), then the other camera effects in their physical order (blur, lens-free
optics, illumination, noise, JPEG, drops). Without render-stage effects it is
:func:`~amscr_ros.rig.camera.render_robot` followed by
:func:`~amscr_ros.rig.camera_effects.apply_camera_effects`, unchanged.

How a frame is drawn (independent of how the tracker measures it)
-----------------------------------------------------------------
Every output pixel is traced back to the jig plane: through the lens (the scene's
``lens_distortion``: the frame is drawn distorted, not warped afterwards), then through
the inverse of the plane's homography (:func:`plane_to_image`: the ideal top view of
:class:`~amscr_ros.rig.camera.CameraSpec`, turned by ``camera_pose``). There the scene
is evaluated in mm:

- the sheet (``background``): its reflectance or, under a backlight, its transmittance,
  with grain (value noise at three scales) and lines box-filtered over the pixel's
  footprint on the plane;
- the clamp block, opaque, over the clamped part of the rod;
- the rod: 16 samples per pixel (an N-rooks pattern) tested against its outline (within
  its half width of the centreline, ended round, flat or obliquely cut); each sample
  inside is shaded (front light: Lambert + Blinn-Phong on a top face with rounded long
  edges; backlight: its transmittance), and the pixel mixes the mean with the sheet;
- under front light, the rod's shadow: the sheet points whose ray to the lamp passes
  through the rod's volume (its footprint raised to ``height_mm``), blurred by the lamp's
  size.

The output is BGR (``colour=True``) or its grey conversion (mono8).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import map_coordinates
from scipy.spatial import cKDTree

from amscr_ros.rig.camera import (
    DEFAULT_CAMERA,
    SHAPE_START_TOLERANCE_M,
    CameraError,
    CameraSpec,
    camera_matrix,
    render_robot,
)
from amscr_ros.rig.camera_effects import (
    RENDER_EFFECTS,
    Background,
    CameraPose,
    LensDistortion,
    Lighting,
    Rod,
    _effect_list,
    apply_camera_effects,
)
from amscr_ros.rig.errors import validate_array
from amscr_ros.vision.cv_compat import undistort_pixels

__all__ = [
    "SceneLook",
    "image_of_plane",
    "plane_of_image",
    "plane_to_image",
    "render_frame",
    "render_scene",
    "scene_look",
]

CENTRELINE_SPACING_MM = 0.02
"""Spacing of the dense centreline the rod's outline is tested against, mm."""

SUBSAMPLES = 16
"""Samples per pixel of the rod's outline (an N-rooks pattern)."""

_ROOKS = (
    np.array(
        [
            ((i + 0.5) / SUBSAMPLES, ((5 * i) % SUBSAMPLES + 0.5) / SUBSAMPLES)
            for i in range(SUBSAMPLES)
        ]
    )
    - 0.5
)
"""Sample offsets (du, dv) within a pixel, px: one per row and column of a 16 x 16 grid."""

_SHADOW_STEPS = 9
"""Heights at which the rod's volume is sampled for its shadow."""

# reflectances of the kinds of sheet, [b, g, r]
_SHEET_COLOUR: dict[str, tuple[float, float, float]] = {
    "plain": (0.9, 0.9, 0.9),
    "paper": (0.88, 0.91, 0.92),
    "graph_paper": (0.88, 0.91, 0.92),
    "cutting_mat": (0.22, 0.42, 0.16),
    "cloth": (0.05, 0.05, 0.06),
    "checkerboard": (0.88, 0.91, 0.92),
}
_LINE_COLOUR: dict[str, tuple[float, float, float]] = {
    "graph_paper": (0.55, 0.75, 0.45),  # the usual green-blue print: less red
    "cutting_mat": (0.55, 0.80, 0.75),  # light yellow-green lines
}
_CLAMP_REFLECTANCE = 0.45
_CLAMP_TRANSMITTANCE = 0.03


@dataclass(frozen=True)
class SceneLook:
    """The render-stage effects of a scene, each defaulted (see :func:`scene_look`)."""

    pose: CameraPose
    rod: Rod
    background: Background | None
    lighting: Lighting
    distortion: tuple[float, ...]


def scene_look(effects: object) -> tuple[SceneLook | None, list[Any]]:
    """Split camera effects into the render stage (None if there is none) and the rest.

    With any render-stage effect, a lens_distortion effect is drawn too (exactly, through
    the lens) and leaves the rest.
    """
    chain = _effect_list(effects)
    look = {e.effect_name: e for e in chain if getattr(e, "effect_name", "") in RENDER_EFFECTS}
    if not look:
        return None, chain
    lens = [e for e in chain if isinstance(e, LensDistortion)]
    rest = [e for e in chain if e not in look.values() and not isinstance(e, LensDistortion)]
    return (
        SceneLook(
            pose=look.get("camera_pose", CameraPose()),
            rod=look.get("rod", Rod()),
            background=look.get("background"),
            lighting=look.get("lighting", Lighting()),
            distortion=tuple(lens[0].coefficients.tolist()) if lens else (0.0,) * 5,
        ),
        rest,
    )


# ------------------------------------------------------------------------ geometry
def plane_to_image(
    camera: CameraSpec = DEFAULT_CAMERA, pose: CameraPose | None = None
) -> NDArray[np.float64]:
    """Homography (3 x 3) from the jig plane (x, y mm, clamp exit at 0) to ideal pixels.

    The ideal camera looks straight down from ``focal_px / px_per_mm`` mm above the plane
    point under the image centre; ``pose`` rotates it about its optical centre (see
    :class:`~amscr_ros.rig.camera_effects.CameraPose`). Without a pose it is the mapping
    ``u = u0 + s x``, ``v = v0 - s y`` of :mod:`amscr_ros.rig.camera`.
    """
    s = camera.px_per_mm
    cx, cy = camera.principal_point
    centre = np.array([(cx - camera.base_u_px) / s, (camera.base_v_px - cy) / s, 0.0])
    # camera axes in the world (columns): x right, y down the image, z the viewing direction
    r_cw = np.diag([1.0, -1.0, -1.0])
    if pose is not None:
        a = math.radians(pose.tilt_axis_deg)
        axis = np.array([math.cos(a), -math.sin(a), 0.0])  # the image axis, in the world
        tilt, _ = cv2.Rodrigues(axis * math.radians(pose.tilt_deg))
        roll, _ = cv2.Rodrigues(np.array([0.0, 0.0, math.radians(pose.roll_deg)]))
        r_cw = tilt @ roll @ r_cw
    # the camera orbits the plane point under the image centre, at the ideal height
    c_w = centre + r_cw @ np.array([0.0, 0.0, -camera.focal_px / s])
    r_wc = r_cw.T
    h = camera_matrix(camera) @ np.column_stack([r_wc[:, 0], r_wc[:, 1], -r_wc @ c_w])
    return np.asarray(h / h[2, 2], dtype=np.float64)


def image_of_plane(
    xy_mm: ArrayLike,
    camera: CameraSpec = DEFAULT_CAMERA,
    pose: CameraPose | None = None,
    distortion: Sequence[float] | None = None,
) -> NDArray[np.float64]:
    """Pixels (u, v) where the camera sees plane points (x, y) mm (through the lens).

    Parameters
    ----------
    xy_mm : array_like, shape (n, 2)
        Points in the jig plane, mm (clamp exit at the origin).
    camera, pose, distortion
        The camera, its pose and plumb_bob coefficients (None: ideal lens).

    Returns
    -------
    ndarray, shape (n, 2)
    """
    pts = np.asarray(xy_mm, dtype=np.float64).reshape(-1, 2)
    hom = plane_to_image(camera, pose) @ np.vstack([pts.T, np.ones(len(pts))])
    ideal = (hom[:2] / hom[2]).T
    if distortion is None or not any(distortion):
        return ideal
    k = camera_matrix(camera)
    rays = np.linalg.solve(k, np.vstack([ideal.T, np.ones(len(ideal))])).T
    seen, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), k, np.asarray(distortion))
    return np.asarray(seen, dtype=np.float64).reshape(-1, 2)


def plane_of_image(
    uv: ArrayLike,
    camera: CameraSpec = DEFAULT_CAMERA,
    pose: CameraPose | None = None,
    distortion: Sequence[float] | None = None,
) -> NDArray[np.float64]:
    """Plane points (x, y) mm seen at pixels (u, v): the inverse of :func:`image_of_plane`."""
    p = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    if distortion is not None and any(distortion):
        p = undistort_pixels(p, camera_matrix(camera), distortion)
    hom = np.linalg.solve(plane_to_image(camera, pose), np.vstack([p.T, np.ones(len(p))]))
    return np.asarray((hom[:2] / hom[2]).T, dtype=np.float64)


@functools.lru_cache(maxsize=4)
def _plane_maps(
    camera: CameraSpec, pose: CameraPose, distortion: tuple[float, ...]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Plane point (H, W, 2) mm of every pixel centre, and its Jacobian (H, W, 2, 2) mm/px."""
    h, w = camera.height_px, camera.width_px
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    xy = plane_of_image(np.stack([uu.ravel(), vv.ravel()], axis=-1), camera, pose, distortion)
    xy = xy.reshape(h, w, 2)
    jac = np.empty((h, w, 2, 2))
    jac[..., 0] = np.gradient(xy, axis=1)  # d(x, y)/du
    jac[..., 1] = np.gradient(xy, axis=0)  # d(x, y)/dv
    xy.setflags(write=False)
    jac.setflags(write=False)
    return xy, jac


# --------------------------------------------------------------------------- sheet
@functools.lru_cache(maxsize=16)
def _grain(seed: int, scale_mm: float, extent_mm: float) -> NDArray[np.float64]:
    """Zero-mean, unit-rms random grid of value noise with ``scale_mm`` cells."""
    n = int(math.ceil(2.0 * extent_mm / scale_mm)) + 4
    g = np.random.default_rng([seed, int(scale_mm * 1000)]).standard_normal((n, n))
    g.setflags(write=False)
    return g


def _value_noise(
    xy: NDArray[np.float64], seed: int, scale_mm: float, extent_mm: float
) -> NDArray[np.float64]:
    g = _grain(seed, scale_mm, extent_mm)
    coords = (xy + extent_mm) / scale_mm + 2.0
    out = map_coordinates(
        g, [coords[..., 1].ravel(), coords[..., 0].ravel()], order=1, mode="wrap"
    )
    return np.asarray(out, dtype=np.float64).reshape(xy.shape[:-1])


def _lines(
    xy: NDArray[np.float64],
    footprint: NDArray[np.float64],
    angle_deg: float,
    pitch: float,
    width: float,
    offset: float,
) -> NDArray[np.float64]:
    """Coverage (0..1) of straight lines ``width`` mm wide every ``pitch`` mm.

    The lines run along the model direction ``angle_deg``; each pixel's coverage is the
    lines' share of its footprint (``footprint`` (H, W, 2, 2): the Jacobian, mm/px)
    across them: a box filter.
    """
    a = math.radians(angle_deg)
    normal = np.array([math.cos(a), math.sin(a)])  # across the lines
    c = xy @ normal - offset
    d = np.abs((c + 0.5 * pitch) % pitch - 0.5 * pitch)  # distance to the nearest line
    fp = np.abs(footprint[..., 0, :] @ normal) + np.abs(footprint[..., 1, :] @ normal)
    fp = np.maximum(fp, 1e-6)
    return np.clip((0.5 * width - d) / fp + 0.5, 0.0, 1.0) * np.minimum(1.0, width / fp)


def _sheet(
    bg: Background | None, xy: NDArray[np.float64], jac: NDArray[np.float64], *, back: bool
) -> NDArray[np.float64]:
    """Reflectance (or transmittance) [b, g, r] of the sheet at each plane point, (H, W, 3)."""
    if bg is None:  # no sheet: the bare light panel, or a white surface under front light
        return np.full((*xy.shape[:-1], 3), 1.0 if back else _SHEET_COLOUR["plain"][0])
    kind = bg.kind
    base = np.array(_SHEET_COLOUR[kind] if bg.colour is None else bg.colour)
    out = np.broadcast_to(base, (*xy.shape[:-1], 3)).copy()
    extent = float(np.abs(xy).max()) + 10.0
    grain = np.zeros(xy.shape[:-1])
    scales = (0.12, 0.5, 3.0) if kind != "cloth" else (0.25, 0.6, 4.0)
    for scale, weight in zip(scales, (0.6, 0.6, 0.5), strict=True):
        grain += weight * _value_noise(xy, bg.seed, scale, extent)
    if kind == "cloth":  # a weave: two crossing line families of threads
        weave = _lines(xy, jac, bg.angle_deg, 0.4, 0.2, bg.offset_x_mm)
        weave += _lines(xy, jac, bg.angle_deg + 90.0, 0.4, 0.2, bg.offset_y_mm)
        grain += 1.5 * (weave - 0.5)
    out *= np.clip(1.0 + bg.texture * grain, 0.0, None)[..., None]
    ang, ox, oy = bg.angle_deg, bg.offset_x_mm, bg.offset_y_mm
    if kind == "checkerboard":
        out *= _checkerboard(bg, xy, jac)[..., None]
    if kind in ("graph_paper", "cutting_mat"):
        if kind == "graph_paper":
            p, w = bg.pitch_mm, bg.line_width_mm
            families = [(p, w, 1.0), (10.0 * p, 2.5 * w, 1.0)]
        else:
            families = [(10.0, 0.35, 1.0), (5.0, 0.12, 0.6)]
        cover = np.zeros(xy.shape[:-1])
        for pitch, width, strength in families:
            for rot, off in ((0.0, ox), (90.0, oy)):
                cover = np.maximum(cover, strength * _lines(xy, jac, ang + rot, pitch, width, off))
        if kind == "cutting_mat":  # the 45 deg guide lines
            for rot in (45.0, -45.0):
                cover = np.maximum(cover, _lines(xy, jac, ang + rot, 50.0, 0.25, ox))
        line = np.array(_LINE_COLOUR[kind])
        mix = bg.line_strength * cover[..., None] if kind == "graph_paper" else cover[..., None]
        out = out * (1.0 - mix) + line * out.mean(axis=-1, keepdims=True) / base.mean() * mix
    return out


def _checkerboard(
    bg: Background, xy: NDArray[np.float64], jac: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Reflectance factor (H, W) of a printed checkerboard: black squares on the paper.

    16 samples per pixel (the N-rooks pattern through the pixel's footprint).
    """
    a = math.radians(bg.angle_deg)
    ex = np.array([math.cos(a), math.sin(a)])  # the board's columns run along the lines
    ey = np.array([-math.sin(a), math.cos(a)])
    size = np.array([(bg.board_cols + 1) * bg.pitch_mm, (bg.board_rows + 1) * bg.pitch_mm])
    origin = np.array([bg.offset_x_mm, bg.offset_y_mm]) - 0.5 * (size[0] * ex + size[1] * ey)
    out = np.empty(xy.shape[:-1])
    for r0 in range(0, xy.shape[0], 32):  # in blocks of rows: 16 samples a pixel is a lot
        q = xy[r0 : r0 + 32, :, None, :] + np.einsum("hwij,sj->hwsi", jac[r0 : r0 + 32], _ROOKS)
        rel = q - origin
        i = np.floor((rel @ ex) / bg.pitch_mm)
        j = np.floor((rel @ ey) / bg.pitch_mm)
        on_board = (i >= 0) & (i <= bg.board_cols) & (j >= 0) & (j <= bg.board_rows)
        black = on_board & (((i + j) % 2) == 0)
        out[r0 : r0 + 32] = 1.0 - 0.93 * black.mean(axis=-1)
    return out


@functools.lru_cache(maxsize=4)
def _static_layer(
    camera: CameraSpec, look: SceneLook
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """What does not move: the lit sheet and the clamp, and the clamp's coverage.

    Returns the grey levels (H, W, 3) and the coverage (H, W).
    """
    xy, jac = _plane_maps(camera, look.pose, look.distortion)
    light = look.lighting
    sheet = _sheet(look.background, xy, jac, back=light.mode == "back")
    if light.mode == "back":
        lit = np.full(xy.shape[:-1], light.level)
        clamp_value = light.level * _CLAMP_TRANSMITTANCE
    else:
        direct = math.sin(math.radians(light.elevation_deg))
        lit = np.full(
            xy.shape[:-1], light.level * (light.ambient + (1.0 - light.ambient) * direct)
        )
        clamp_value = float(lit.flat[0]) * _CLAMP_REFLECTANCE
    img = sheet * lit[..., None]
    clamp = _clamp_cover(camera, look, xy, jac)
    img = img * (1.0 - clamp[..., None]) + clamp_value * clamp[..., None]
    for a in (img, clamp):
        a.setflags(write=False)
    return img, clamp


def _clamp_cover(
    camera: CameraSpec, look: SceneLook, xy: NDArray[np.float64], jac: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Coverage (H, W) of the clamp block ``|x| <= w/2, -l <= y <= 0`` (16 samples per pixel)."""
    half, length = 0.5 * camera.clamp_block_width_mm, camera.clamp_block_length_mm
    near = (np.abs(xy[..., 0]) <= half + 2.0) & (xy[..., 1] <= 2.0) & (xy[..., 1] >= -length - 2.0)
    cover = np.zeros(xy.shape[:-1])
    iv, iu = np.nonzero(near)
    if iv.size == 0:
        return cover
    q = xy[iv, iu][:, None, :] + np.einsum("nij,sj->nsi", jac[iv, iu], _ROOKS)
    inside = (np.abs(q[..., 0]) <= half) & (q[..., 1] <= 0.0) & (q[..., 1] >= -length)
    cover[iv, iu] = inside.mean(axis=1)
    return cover


# ----------------------------------------------------------------------------- rod
@dataclass(frozen=True)
class _RodModel:
    """The rod's centreline, dense, with what the outline test needs."""

    pts: NDArray[np.float64]  # (n, 2) mm, from inside the clamp to the tip
    tangent: NDArray[np.float64]  # (n, 2) unit
    s: NDArray[np.float64]  # (n,) arc length from the clamp exit, mm (negative inside it)
    tree: cKDTree
    radius: float
    rod: Rod

    @classmethod
    def of(cls, shape_mm: NDArray[np.float64], camera: CameraSpec, rod: Rod) -> _RodModel:
        clamped = np.array([[0.0, -camera.clamp_length_mm]])
        pts = np.vstack([clamped, shape_mm]) if camera.clamp_length_mm > 0 else shape_mm
        seg = np.hypot(*np.diff(pts, axis=0).T)
        keep = np.concatenate([[True], seg > 1e-12])
        pts = pts[keep]
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        n = max(2, int(math.ceil(cum[-1] / CENTRELINE_SPACING_MM)) + 1)
        sd = np.linspace(0.0, cum[-1], n)
        dense = np.stack([np.interp(sd, cum, pts[:, 0]), np.interp(sd, cum, pts[:, 1])], axis=-1)
        t = np.gradient(dense, axis=0)
        t /= np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-15)[:, None]
        # the end's own direction: that of the given shape's last segment
        t[-1] = (pts[-1] - pts[-2]) / np.hypot(*(pts[-1] - pts[-2]))
        clamp_len = camera.clamp_length_mm if camera.clamp_length_mm > 0 else 0.0
        return cls(
            pts=dense,
            tangent=t,
            s=sd - clamp_len,
            tree=cKDTree(dense),
            radius=0.5 * camera.robot_width_mm,
            rod=rod,
        )

    def locate(
        self, q: NDArray[np.float64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.int64]]:
        """For points q (..., 2) mm: inside the rod?, lateral offset / radius, nearest index."""
        flat = q.reshape(-1, 2)
        d, idx = self.tree.query(flat, distance_upper_bound=2.0 * self.radius + 0.1)
        far = idx >= len(self.pts)  # farther than the bound: outside, whatever the end
        idx = np.where(far, len(self.pts) - 1, idx)
        c, t = self.pts[idx], self.tangent[idx]
        rel = flat - c
        lateral = rel[:, 0] * -t[:, 1] + rel[:, 1] * t[:, 0]  # along the left normal
        inside = d <= self.radius
        end = self.rod.end
        if end != "round":
            tip, tt = self.pts[-1], self.tangent[-1]
            r2 = flat - tip
            along = r2 @ tt
            across = r2 @ np.array([-tt[1], tt[0]])
            cut = math.tan(math.radians(self.rod.cut_deg)) if end == "oblique" else 0.0
            near_end = self.s[idx] > self.s[-1] - 2.0 * self.radius * (1.0 + abs(cut)) - 0.1
            beyond = along > cut * across
            inside &= ~(near_end & beyond)
            # the body's sides continue straight up to the cut face
            lateral = np.where(near_end & (idx == len(self.pts) - 1), across, lateral)
            inside |= near_end & ~beyond & (np.abs(across) <= self.radius) & (along > -self.radius)
            inside &= ~far
        shape = q.shape[:-1]
        return inside.reshape(shape), (lateral / self.radius).reshape(shape), idx.reshape(shape)


def _rod_shading(
    model: _RodModel, lateral: NDArray[np.float64], idx: NDArray[np.int64], light: Lighting
) -> NDArray[np.float64]:
    """Grey level [b, g, r] (..., 3) of rod samples at relative lateral offsets."""
    colour = np.array(model.rod.colour)
    if light.mode == "back":
        return np.broadcast_to(light.level * model.rod.transmittance, (*lateral.shape, 3)).copy()
    rho = max(model.rod.edge_radius, 1e-6)
    flat = 1.0 - rho
    over = np.clip((np.abs(lateral) - flat) / rho, 0.0, 1.0)
    beta = np.arcsin(over)  # tilt of the surface normal on the rounded edges
    t = model.tangent[idx]
    n_plane = np.stack([-t[..., 1], t[..., 0]], axis=-1) * np.sign(lateral)[..., None]
    normal = np.concatenate([n_plane * np.sin(beta)[..., None], np.cos(beta)[..., None]], axis=-1)
    e, a = math.radians(light.elevation_deg), math.radians(light.azimuth_deg)
    to_lamp = np.array([-math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)])
    half = to_lamp + np.array([0.0, 0.0, 1.0])
    half /= np.linalg.norm(half)
    diffuse = np.clip(normal @ to_lamp, 0.0, None)
    spec = np.clip(normal @ half, 0.0, None) ** light.shininess
    grey = light.level * (light.ambient + (1.0 - light.ambient) * diffuse)
    return grey[..., None] * colour + (light.specular * spec)[..., None]


def _band(
    uv: NDArray[np.float64], shape: tuple[int, int], thickness: float
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pixels within ``thickness / 2`` of the polyline ``uv`` (rows, columns)."""
    mask = np.zeros(shape, np.uint8)
    poly = np.round(uv * 16.0).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(mask, [poly], False, 1, max(1, int(math.ceil(thickness))), cv2.LINE_8, 4)
    iv, iu = np.nonzero(mask)
    return iv, iu


def render_scene(
    shape_xy_m: ArrayLike, camera: CameraSpec, look: SceneLook, *, colour: bool = False
) -> NDArray[np.uint8]:
    """Draw one frame of the robot with the render-stage effects ``look`` (module docstring).

    Parameters
    ----------
    shape_xy_m : array_like, shape (k, 2), k >= 2
        Centreline (m) from the clamp exit (0, 0) to the tip (model.md axes).
    camera : CameraSpec
        Image size, scale, base pixel, focal length, robot width and clamp.
    look : SceneLook
        Pose, rod, background, lighting, lens (:func:`scene_look`).
    colour : bool
        Return BGR (H, W, 3) instead of mono8 (H, W).

    Returns
    -------
    ndarray of uint8
    """
    pts = validate_array("shape_xy_m (m)", shape_xy_m, shape=(None, 2), error=CameraError)
    if pts.ndim != 2 or pts.shape[0] < 2:
        raise CameraError(f"shape_xy_m must have shape (k, 2) with k >= 2, got {pts.shape}")
    if np.hypot(*pts[0]) > SHAPE_START_TOLERANCE_M:
        raise CameraError(
            "shape_xy_m must start at the clamp exit (0, 0) "
            f"within {SHAPE_START_TOLERANCE_M:g} m, got ({pts[0, 0]:g}, {pts[0, 1]:g}) m"
        )
    static, clamp = _static_layer(camera, look)
    xy, jac = _plane_maps(camera, look.pose, look.distortion)
    model = _RodModel.of(pts * 1e3, camera, look.rod)
    hw = (camera.height_px, camera.width_px)
    step = max(1, int(0.2 / CENTRELINE_SPACING_MM))
    uv = image_of_plane(model.pts[::step], camera, look.pose, look.distortion)
    centre_jac = jac[hw[0] // 2, hw[1] // 2]
    scale = 1.0 / max(math.sqrt(abs(float(np.linalg.det(centre_jac)))), 1e-9)  # px/mm
    iv, iu, cover, shade = _draw_rod(model, xy, jac, uv, hw, scale, look.lighting)
    img = static.copy()
    light = look.lighting
    if light.mode == "front" and light.ambient < 1.0:
        full = np.zeros(hw)
        full[iv, iu] = cover
        img *= _shadow_factor(full, model, light, centre_jac, clamp)[..., None]
    cover = cover * (1.0 - clamp[iv, iu])  # the clamp covers the clamped part of the rod
    img[iv, iu] = img[iv, iu] * (1.0 - cover[:, None]) + shade * cover[:, None]
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return out if colour else np.asarray(cv2.cvtColor(out, cv2.COLOR_BGR2GRAY), dtype=np.uint8)


def _draw_rod(
    model: _RodModel,
    xy: NDArray[np.float64],
    jac: NDArray[np.float64],
    uv: NDArray[np.float64],
    hw: tuple[int, int],
    scale: float,
    light: Lighting,
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """The rod's pixels: rows, columns, coverage (n,) and mean shade (n, 3) of the part inside.

    Pixels whose centre lies clearly inside (or outside) the outline are taken whole
    (shaded at their centre); pixels on the outline, and all near a cut end, get 16 samples.
    """
    iv, iu = _band(uv, hw, 4.2 * model.radius * scale + 6.0)
    if iv.size == 0:
        return iv, iu, np.zeros(0), np.zeros((0, 3))
    q0 = xy[iv, iu]
    inside0, lateral0, idx0 = model.locate(q0)
    d0 = np.abs(lateral0) * model.radius
    reach = 0.75 / scale + 1e-9  # half a pixel's diagonal, mm
    near_end = model.s[idx0] > model.s[-1] - 3.0 * model.radius - 2.0 * reach
    # distance of the centre to the outline, from the nearest centreline point (round ends)
    dist = np.hypot(*(q0 - model.pts[idx0]).T)
    whole = ~near_end & (dist <= model.radius - reach)
    edge = near_end | (np.abs(dist - model.radius) < reach)
    cover = np.where(whole, 1.0, 0.0)
    shade = np.zeros((len(iv), 3))
    if whole.any():
        shade[whole] = _rod_shading(model, lateral0[whole], idx0[whole], light)
    if edge.any():
        ev, eu = iv[edge], iu[edge]
        q = xy[ev, eu][:, None, :] + np.einsum("nij,sj->nsi", jac[ev, eu], _ROOKS)
        inside, lateral, idx = model.locate(q)
        cover[edge] = inside.mean(axis=1)
        sh = _rod_shading(model, np.clip(lateral, -1.0, 1.0), idx, light)
        shade[edge] = (sh * inside[..., None]).sum(axis=1) / np.maximum(inside.sum(axis=1), 1)[
            :, None
        ]
    del d0, inside0
    keep = cover > 0.0
    return iv[keep], iu[keep], cover[keep], shade[keep]


def _shadow_factor(
    cover: NDArray[np.float64],
    model: _RodModel,
    light: Lighting,
    centre_jac: NDArray[np.float64],
    clamp: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Light left on the sheet (H, W), relative to full light, where the rod blocks the lamp.

    A sheet point is in shadow where its ray to the lamp passes through the rod's volume:
    the rod's footprint (its coverage ``cover``) shifted toward the lamp by every height
    up to ``height_mm`` (the shift in px from the Jacobian at the image centre), then
    blurred by the lamp's size.
    """
    e, a = math.radians(light.elevation_deg), math.radians(light.azimuth_deg)
    toward = np.array([-math.sin(a), math.cos(a)])  # from a sheet point toward the lamp, mm
    per_mm = np.linalg.inv(centre_jac)  # px per mm
    h, w = cover.shape
    shadow = np.zeros_like(cover)
    for z in np.linspace(0.0, model.rod.height_mm, _SHADOW_STEPS):
        du, dv = per_mm @ (toward * z / math.tan(e))
        # the shadow at p is the footprint at p + shift: move the footprint by -shift
        m = np.array([[1.0, 0.0, -du], [0.0, 1.0, -dv]])
        moved = cv2.warpAffine(cover, m, (w, h), flags=cv2.INTER_LINEAR, borderValue=0.0)
        np.maximum(shadow, moved, out=shadow)
    soft_px = light.shadow_softness_mm / math.sqrt(abs(float(np.linalg.det(centre_jac))))
    if soft_px > 0.3:
        shadow = np.asarray(cv2.GaussianBlur(shadow, (0, 0), soft_px), dtype=np.float64)
    direct = math.sin(e) * (1.0 - light.ambient)
    factor = (light.ambient + direct * (1.0 - shadow)) / (light.ambient + direct)
    return np.asarray(1.0 - (1.0 - factor) * (1.0 - clamp), dtype=np.float64)


def render_frame(
    shape_xy_m: ArrayLike,
    camera: CameraSpec | None,
    effects: object,
    rng: np.random.Generator,
    t: float,
    *,
    colour: bool = False,
) -> NDArray[np.uint8] | None:
    """One camera frame of the simulated rig: the scene drawn, then the camera effects.

    Parameters
    ----------
    shape_xy_m : array_like, shape (k, 2)
        Centreline (m) from the clamp exit to the tip.
    camera : CameraSpec or None
        The camera (default :data:`~amscr_ros.rig.camera.DEFAULT_CAMERA`).
    effects : sequence or mapping of camera effects
        All the scene's camera effects (``scene.effects_in("camera")``): the render-stage
        ones draw the scene, the others run after it in their physical order.
    rng : numpy.random.Generator
        The camera's random stream (noise, drops).
    t : float
        Frame time, s.
    colour : bool
        BGR (H, W, 3) frames instead of mono8.

    Returns
    -------
    ndarray of uint8 or None
        The frame, or None if it was dropped.
    """
    camera = DEFAULT_CAMERA if camera is None else camera
    if not isinstance(camera, CameraSpec):
        raise CameraError(f"camera must be a CameraSpec, got {type(camera).__name__}")
    look, rest = scene_look(effects)
    if look is None:
        frame = render_robot(shape_xy_m, camera)
        if colour:
            frame = np.asarray(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    else:
        frame = render_scene(shape_xy_m, camera, look, colour=colour)
    return apply_camera_effects(frame, rest, rng, t, camera=camera)
