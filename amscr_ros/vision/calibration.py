"""Camera calibration: where the rig is in the image, from the robot itself.

A lab's camera is never square to the jig: it is rolled a degree or two, its scale is
whatever the lens and height give, the clamp sits wherever it was screwed down. The
tracker needs three numbers for that (:mod:`amscr_ros.vision.geometry`): the base pixel
(the clamp exit), the roll (the image direction of the straight robot) and the scale
(px/mm); and, for a real lens, the intrinsics and distortion; and, for a tilted camera,
the plane's homography. This module finds them:

- :func:`calibrate_zero_field`: from ONE frame of the straight robot at zero field. The
  robot is the target: its axis gives the roll, the clamp block's top edge where the
  axis meets it gives the base pixel, and its known free length (exit to tip) the scale.
- :func:`calibrate_intrinsics`: intrinsics and lens distortion from checkerboard images
  (``cv2.findChessboardCorners`` + ``cv2.calibrateCamera``), with the reprojection error.
- :func:`refine_with_board`: a board lying flat on the jig plane gives the plane's
  homography (tilt, and a scale that does not rest on the robot's length); the
  zero-field frame still gives the origin and the +y direction.

The result, :class:`CameraCalibration`, is what the tracker reads (it has every field of
:class:`~amscr_ros.vision.frame.CameraGeometry`), and what :func:`save_calibration` and
:func:`load_calibration` write to and read from a YAML file. A frame that cannot be used
raises :class:`~amscr_ros.vision.errors.CalibrationError` with one line saying why.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from amscr_ros.vision.cv_compat import undistort_pixels
from amscr_ros.vision.errors import CalibrationError, SourceError
from amscr_ros.vision.frame import foreground_map, prepare_frame, sample
from amscr_ros.vision.geometry import RigView, image_angle, similarity_homography
from amscr_ros.vision.section import sample_sections
from amscr_ros.vision.sources import read_frame_file

__all__ = [
    "CALIBRATION_VERSION",
    "CameraCalibration",
    "Intrinsics",
    "calibrate_intrinsics",
    "calibrate_zero_field",
    "load_calibration",
    "read_image",
    "refine_with_board",
    "save_calibration",
]

CALIBRATION_VERSION = 1
"""Version of the calibration file layout (the key ``amscr_camera_calibration``)."""

MAX_STRAY_PX = 1.0
"""Largest rms distance (px) of the robot's centre from a line in a zero-field frame."""

WIDTH_TOLERANCE = 0.4
"""Largest relative difference between the measured and the given robot width."""


@dataclass(frozen=True)
class Intrinsics:
    """A camera's intrinsic matrix and lens distortion.

    Parameters
    ----------
    camera_matrix : ndarray, shape (3, 3)
        K, px.
    distortion : tuple of float
        plumb_bob (k1, k2, p1, p2, k3).
    reprojection_error_px : float or None
        Rms reprojection error of the board corners (None when not from a board).
    images_used : int
        Board images the calibration used.
    """

    camera_matrix: NDArray[np.float64]
    distortion: tuple[float, ...]
    reprojection_error_px: float | None = None
    images_used: int = 0


@dataclass(frozen=True)
class CameraCalibration:
    """Everything the tracker needs to know about the camera and the rig in its image.

    Parameters
    ----------
    width_px, height_px : int
        Image size, px.
    camera_matrix : tuple of 3 tuples of 3 floats
        K, px (a pinhole centred in the image when no board calibrated it).
    distortion : tuple of 5 floats or None
        plumb_bob coefficients; None: an ideal lens.
    base_u_px, base_v_px : float
        The clamp exit in the ideal (undistorted) image, px.
    roll_deg : float
        Image angle of the rig's +y (the straight robot) at the clamp exit, deg (model
        convention: 0 is up the image, positive counter-clockwise).
    px_per_mm : float
        Scale along the robot at the clamp exit, px/mm.
    homography : tuple of 3 tuples of 3 floats or None
        Rig plane (mm) -> ideal pixels, when a board on the jig refined the frame (it
        holds the base, roll and scale too); None: the similarity of the three above.
    robot_width_mm, free_length_mm : float
        The robot's in-plane width and free length, mm.
    clamp_block_width_mm, clamp_block_length_mm : float
        The clamp block's size, mm.
    polarity : {"dark", "light"}
        The robot darker or lighter than the sheet.
    rod_end : {"round", "flat", "cut"}
        The free end's shape seen in the zero-field frame.
    straightness_px : float
        Rms distance of the robot's centre from its fitted line, px.
    reprojection_error_px : float or None
        Of the board corners, when a board calibrated the lens.
    source : str
        What it was made from.
    """

    width_px: int
    height_px: int
    camera_matrix: tuple[tuple[float, float, float], ...]
    distortion: tuple[float, ...] | None
    base_u_px: float
    base_v_px: float
    roll_deg: float
    px_per_mm: float
    homography: tuple[tuple[float, float, float], ...] | None = None
    robot_width_mm: float = 1.0
    free_length_mm: float = 25.0
    clamp_block_width_mm: float = 6.0
    clamp_block_length_mm: float = 8.0
    polarity: Literal["dark", "light"] = "dark"
    rod_end: Literal["round", "flat", "cut"] = "round"
    straightness_px: float = 0.0
    reprojection_error_px: float | None = None
    source: str = ""

    @property
    def focal_px(self) -> float:
        """Focal length (K[0][0]), px."""
        return float(self.camera_matrix[0][0])

    @property
    def view(self) -> RigView:
        """The pixel <-> rig plane mapping of this calibration."""
        return RigView.of(self)

    def as_dict(self) -> dict[str, Any]:
        """The calibration file's content (see :func:`save_calibration`)."""
        return {
            "amscr_camera_calibration": CALIBRATION_VERSION,
            "image": {"width_px": self.width_px, "height_px": self.height_px},
            "intrinsics": {
                "camera_matrix": [list(row) for row in self.camera_matrix],
                "distortion": None if self.distortion is None else list(self.distortion),
                "reprojection_error_px": self.reprojection_error_px,
            },
            "rig_frame": {
                "base_px": [self.base_u_px, self.base_v_px],
                "roll_deg": self.roll_deg,
                "px_per_mm": self.px_per_mm,
                "homography": None
                if self.homography is None
                else [list(row) for row in self.homography],
                "straightness_px": self.straightness_px,
            },
            "robot": {
                "width_mm": self.robot_width_mm,
                "free_length_mm": self.free_length_mm,
                "polarity": self.polarity,
                "rod_end": self.rod_end,
            },
            "clamp": {
                "block_width_mm": self.clamp_block_width_mm,
                "block_length_mm": self.clamp_block_length_mm,
            },
            "source": self.source,
        }


def _matrix(value: ArrayLike) -> tuple[tuple[float, float, float], ...]:
    m = np.asarray(value, dtype=np.float64).reshape(3, 3)
    return tuple((float(r[0]), float(r[1]), float(r[2])) for r in m)


def default_matrix(width_px: int, height_px: int, focal_px: float) -> NDArray[np.float64]:
    """A pinhole of ``focal_px`` centred in the image."""
    return np.array(
        [
            [focal_px, 0.0, (width_px - 1) / 2.0],
            [0.0, focal_px, (height_px - 1) / 2.0],
            [0, 0, 1.0],
        ]
    )


# --------------------------------------------------------------------------- files
def save_calibration(calibration: CameraCalibration, path: str | Path) -> Path:
    """Write ``calibration`` as YAML to ``path`` (folders created); return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    text = "# amscr camera calibration (amscr camera-calibrate); read by the tracker\n"
    text += yaml.safe_dump(calibration.as_dict(), sort_keys=False, default_flow_style=None)
    p.write_text(text, encoding="utf-8")
    return p


def load_calibration(path: str | Path) -> CameraCalibration:
    """Read a calibration file written by :func:`save_calibration`.

    Raises
    ------
    CalibrationError
        A missing or unreadable file, YAML that does not parse, or content that is not a
        calibration (the message names the file and the key).
    """
    p = Path(path)
    if not p.is_file():
        raise CalibrationError(f"calibration file {p} does not exist")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise CalibrationError(
            f"calibration file {p} cannot be read: {err}".splitlines()[0]
        ) from err
    if not isinstance(data, dict) or "amscr_camera_calibration" not in data:
        raise CalibrationError(
            f"{p} is not a camera calibration (no amscr_camera_calibration key; "
            "make one with amscr camera-calibrate)"
        )
    if data["amscr_camera_calibration"] != CALIBRATION_VERSION:
        raise CalibrationError(
            f"{p}: calibration version {data['amscr_camera_calibration']!r} is not "
            f"{CALIBRATION_VERSION}"
        )
    try:
        img, intr, frame = data["image"], data["intrinsics"], data["rig_frame"]
        robot, clamp = data.get("robot", {}), data.get("clamp", {})
        d = intr.get("distortion")
        h = frame.get("homography")
        cal = CameraCalibration(
            width_px=_int(img["width_px"], "image.width_px", 16, 100000),
            height_px=_int(img["height_px"], "image.height_px", 16, 100000),
            camera_matrix=_matrix(intr["camera_matrix"]),
            distortion=None if d is None else tuple(float(x) for x in d),
            base_u_px=_num(frame["base_px"][0], "rig_frame.base_px[0]"),
            base_v_px=_num(frame["base_px"][1], "rig_frame.base_px[1]"),
            roll_deg=_num(frame["roll_deg"], "rig_frame.roll_deg", -180.0, 180.0),
            px_per_mm=_num(frame["px_per_mm"], "rig_frame.px_per_mm", 1e-3, 1e4),
            homography=None if h is None else _matrix(h),
            robot_width_mm=_num(robot.get("width_mm", 1.0), "robot.width_mm", 1e-3, 100.0),
            free_length_mm=_num(
                robot.get("free_length_mm", 25.0), "robot.free_length_mm", 1e-3, 1e4
            ),
            clamp_block_width_mm=_num(
                clamp.get("block_width_mm", 6.0), "clamp.block_width_mm", 1e-3, 1e3
            ),
            clamp_block_length_mm=_num(
                clamp.get("block_length_mm", 8.0), "clamp.block_length_mm", 1e-3, 1e3
            ),
            polarity=robot.get("polarity", "dark"),
            rod_end=robot.get("rod_end", "round"),
            straightness_px=float(frame.get("straightness_px", 0.0)),
            reprojection_error_px=intr.get("reprojection_error_px"),
            source=str(data.get("source", "")),
        )
    except (KeyError, IndexError, TypeError, ValueError) as err:
        raise CalibrationError(f"{p}: missing or malformed entry {err}") from err
    if cal.distortion is not None and len(cal.distortion) not in (4, 5):
        raise CalibrationError(f"{p}: intrinsics.distortion must have 4 or 5 coefficients")
    if cal.polarity not in ("dark", "light") or cal.rod_end not in ("round", "flat", "cut"):
        raise CalibrationError(f"{p}: robot.polarity or robot.rod_end is not a known value")
    return cal


def _num(value: Any, name: str, low: float = -1e7, high: float = 1e7) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name}: {value!r} is not a number")
    x = float(value)
    if not (math.isfinite(x) and low <= x <= high):
        raise ValueError(f"{name}={x:g} outside [{low:g}, {high:g}]")
    return x


def _int(value: Any, name: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{name}: {value!r} is not a whole number in [{low}, {high}]")
    return int(value)


def read_image(path: str | Path) -> NDArray[np.uint8]:
    """An image file as uint8 (grey or BGR), or :class:`CalibrationError` naming the file.

    :func:`amscr_ros.vision.sources.read_frame_file`, with the calibration's error.
    """
    try:
        return read_frame_file(path)
    except SourceError as err:
        raise CalibrationError(str(err)) from None


# --------------------------------------------------------------- zero-field frame
@dataclass(frozen=True)
class _Rod:
    """The straight robot found in a frame, before the scale is known."""

    polarity: Literal["dark", "light"]
    centre: NDArray[np.float64]  # a point on its axis, px
    direction: NDArray[np.float64]  # unit vector along the axis, px
    half_length: float  # px, from the centre along the axis
    width_px: float


def calibrate_zero_field(
    image: NDArray[np.uint8],
    *,
    free_length_mm: float = 25.0,
    robot_width_mm: float = 1.0,
    clamp_block_width_mm: float = 6.0,
    clamp_block_length_mm: float = 8.0,
    intrinsics: Intrinsics | None = None,
    focal_px: float | None = None,
    source: str = "",
) -> CameraCalibration:
    """The rig frame from one frame of the straight robot at zero field.

    How: the longest thin object standing out of the background is the robot (with its
    clamp, :func:`_find_rod`); the end where the sides stand out too is the clamp's
    (:func:`_find_exit`: the block's top edge, where the robot's axis meets it, is the
    clamp exit); the tracker's own stages then measure the straight robot with that
    first guess (its edges, so a shadow or a highlight does not move it; its end, round,
    flat or cut): the line through the measured centreline gives the roll, the exit and
    the tip projected on it the length, and the known free length the scale. Twice, the
    second time from the first result.

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W) or (H, W, 3)
        The frame: the whole straight robot, its clamp block at one end.
    free_length_mm, robot_width_mm : float
        The robot's free length (clamp exit to tip) and in-plane width, mm.
    clamp_block_width_mm, clamp_block_length_mm : float
        The clamp block's size, mm.
    intrinsics : Intrinsics, optional
        The lens (from :func:`calibrate_intrinsics`); points are undistorted. Default: an
        ideal pinhole of ``focal_px``.
    focal_px : float, optional
        The pinhole's focal length without intrinsics (default: the image width; it
        matters only with distortion).
    source : str
        A note on what the frame was (a file name), kept in the result.

    Returns
    -------
    CameraCalibration

    Raises
    ------
    CalibrationError
        The frame cannot be used (no robot, robot at the border, not straight, no clamp,
        or its width disagrees with its length), with one line saying why.
    """
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise CalibrationError("the zero-field frame must be a uint8 image (grey or BGR)")
    if image.ndim == 3 and image.shape[2] == 4:
        image = np.asarray(cv2.cvtColor(image, cv2.COLOR_BGRA2BGR), dtype=np.uint8)
    for name, value in (
        ("free_length_mm", free_length_mm),
        ("robot_width_mm", robot_width_mm),
        ("clamp_block_width_mm", clamp_block_width_mm),
        ("clamp_block_length_mm", clamp_block_length_mm),
    ):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise CalibrationError(f"{name} must be a positive number of mm, got {value!r}")
    h, w = image.shape[:2]
    k = (
        np.asarray(intrinsics.camera_matrix, dtype=np.float64)
        if intrinsics is not None
        else default_matrix(w, h, float(focal_px) if focal_px else float(w))
    )
    d = tuple(intrinsics.distortion) if intrinsics is not None else None
    found = _find_rod(image)
    # the robot's colour is read two ways (_sheet_and_robot): the pixel most different
    # from the sheet across the piece (right beside a shadow or a line), or on the piece's
    # axis (right when the robot's edges are darker than its middle, a front-lit rod);
    # the first that gives a consistent calibration is kept
    first: CalibrationError | None = None
    for pick in _PICKS:
        try:
            result = _zero_field_pass(
                image,
                found,
                pick,
                k,
                d,
                free_length_mm,
                robot_width_mm,
                clamp_block_width_mm,
                clamp_block_length_mm,
                source,
            )
        except CalibrationError as err:
            first = first or err
            continue
        return dataclasses.replace(
            result,
            reprojection_error_px=None if intrinsics is None else intrinsics.reprojection_error_px,
        )
    assert first is not None
    raise first


_WIDE = "wide at the scale its length gives"

_PICKS: tuple[Literal["extreme", "axis"], ...] = ("extreme", "axis")


def _zero_field_pass(
    image: NDArray[np.uint8],
    rod: _Rod,
    pick: Literal["extreme", "axis"],
    k: NDArray[np.float64],
    d: tuple[float, ...] | None,
    free_length_mm: float,
    robot_width_mm: float,
    clamp_block_width_mm: float,
    clamp_block_length_mm: float,
    source: str,
) -> CameraCalibration:
    """:func:`calibrate_zero_field` with the robot's colour read one way (``pick``)."""
    # the piece found may be widened by a shadow; its length (robot, maybe clamp) bounds
    # the scale from above, and so the robot's width in px
    bound = robot_width_mm * 2.0 * rod.half_length / free_length_mm * 1.1
    rod = dataclasses.replace(rod, width_px=min(rod.width_px, bound))
    core_w, core_c, core_d = _core(image, rod, pick)
    if core_d @ rod.direction < 0:
        core_d = -core_d
    rod = dataclasses.replace(rod, width_px=core_w, centre=core_c, direction=core_d)
    # the polarity as the tracker defines it (the mean over the colour channels): a red
    # rod on a blue card is lighter in one channel, darker in the mean
    _, sheet_c, robot_c = _sheet_and_robot(image, rod, rod.width_px, pick)
    polarity: Literal["dark", "light"] = (
        "light" if float(np.mean(robot_c - sheet_c)) > 0.0 else "dark"
    )
    rod = dataclasses.replace(rod, polarity=polarity)
    # a first scale from the width (the tracker's sections need the width right)
    scale = rod.width_px / robot_width_mm
    diff = _difference_map(image, rod, rod.width_px, pick)
    exit_a = _find_exit(diff, rod, rod.width_px, None)
    if exit_a > 0:  # make the axis run from the clamp toward the tip
        rod = dataclasses.replace(rod, direction=-rod.direction)
        exit_a = -exit_a
    # the piece from the exit to its far end is about the free length: a second scale
    # that does not rest on the core's width (a stripe of highlight or a dark edge along
    # a front-lit rod can pass for a narrow core, a shadow beside it for a wide one); it
    # is tried when they disagree, unless a core wider than the length allows failed the
    # width check (that check is what refuses a wrong free length or robot width)
    by_length = (rod.half_length - exit_a) / free_length_mm
    tries: list[tuple[float, float]] = [(scale, 0.0)]
    if abs(scale / by_length - 1.0) > WIDTH_TOLERANCE:
        # the core may be an edge of the robot: the march is tried from beside it too
        tries += [(by_length, shift) for shift in (0.0, -0.4, 0.4, -0.2, 0.2)]
    normal = np.array([-rod.direction[1], rod.direction[0]])
    result = None
    failure: CalibrationError | None = None
    for scale, shift in tries:
        base = rod.centre + exit_a * rod.direction + shift * scale * robot_width_mm * normal
        guess = _provisional(
            image,
            k,
            d,
            base,
            rod.direction,
            scale,
            robot_width_mm,
            free_length_mm,
            clamp_block_width_mm,
            clamp_block_length_mm,
            rod.polarity,
        )
        try:
            result = _measure_straight(image, guess, diff, free_length_mm, robot_width_mm, source)
            break
        except CalibrationError as err:
            failure = failure or err
            if _WIDE in str(err) and scale > by_length * (1.0 + WIDTH_TOLERANCE):
                raise
    if result is None:
        assert failure is not None
        raise failure
    # a second pass from the first result
    guess = dataclasses.replace(
        guess,
        base_u_px=result.base_u_px,
        base_v_px=result.base_v_px,
        roll_deg=result.roll_deg,
        px_per_mm=result.px_per_mm,
    )
    return _measure_straight(image, guess, diff, free_length_mm, robot_width_mm, source)


def _provisional(
    image: NDArray[np.uint8],
    k: NDArray[np.float64],
    d: tuple[float, ...] | None,
    base_seen: NDArray[np.float64],
    up_seen: NDArray[np.float64],
    scale: float,
    robot_width_mm: float,
    free_length_mm: float,
    clamp_block_width_mm: float,
    clamp_block_length_mm: float,
    polarity: Literal["dark", "light"],
) -> CameraCalibration:
    """A first calibration from the found piece: its exit, its direction, its length."""
    h, w = image.shape[:2]
    ahead = base_seen + 5.0 * up_seen
    pts = np.vstack([base_seen, ahead])
    ideal = undistort_pixels(pts, k, d) if d is not None else pts
    du, dv = ideal[1] - ideal[0]
    return CameraCalibration(
        width_px=w,
        height_px=h,
        camera_matrix=_matrix(k),
        distortion=None if d is None else tuple(float(x) for x in d),
        base_u_px=float(ideal[0, 0]),
        base_v_px=float(ideal[0, 1]),
        roll_deg=math.degrees(image_angle(du, dv)),
        px_per_mm=scale,
        robot_width_mm=float(robot_width_mm),
        free_length_mm=float(free_length_mm),
        clamp_block_width_mm=float(clamp_block_width_mm),
        clamp_block_length_mm=float(clamp_block_length_mm),
        polarity=polarity,
    )


def _measure_straight(
    image: NDArray[np.uint8],
    guess: CameraCalibration,
    diff: NDArray[np.float32],
    free_length_mm: float,
    robot_width_mm: float,
    source: str,
) -> CameraCalibration:
    """One pass: the tracker's stages on the straight robot with the calibration ``guess``."""
    from amscr_ros.vision.end import find_end
    from amscr_ros.vision.march import march_centreline
    from amscr_ros.vision.options import TrackerOptions
    from amscr_ros.vision.refine import refine_centreline
    from amscr_ros.vision.result import Invalid
    from amscr_ros.vision.tangent import tip_tangent

    options = TrackerOptions(expected_length_mm=None, polarity=guess.polarity)
    frame = prepare_frame(image, guess, options)
    if isinstance(frame, Invalid):
        raise CalibrationError(f"the robot cannot be measured at the clamp found: {frame.reason}")
    march = march_centreline(frame, options)
    if isinstance(march, Invalid):
        raise CalibrationError(f"the robot cannot be followed from the clamp: {march.reason}")
    end = find_end(frame, march, options)
    if isinstance(end, Invalid):
        raise CalibrationError(f"the robot's free end cannot be found: {end.reason}")
    line = refine_centreline(frame, march, end, options)
    tangent = tip_tangent(frame, line, options)
    w_px = frame.robot_width_px
    s_nom = line.s_nom
    inner = (s_nom > 2.0 * w_px) & (s_nom < s_nom[-1] - 2.0 * w_px)
    if inner.sum() < 8:
        raise CalibrationError("the robot is too short in this frame to calibrate from it")
    view = frame.view
    ideal = view.ideal_of_image(line.points[inner])
    c0, direction, stray = _robust_line(ideal)
    if stray > MAX_STRAY_PX:
        raise CalibrationError(
            f"the robot is not straight: its centre strays {stray:.2f} px rms from a line "
            f"(at most {MAX_STRAY_PX:g} px; a zero-field frame shows it straight)"
        )
    # the clamp exit: the block's edge where the axis meets it, searched near the guess
    seen_dir = line.points[-1] - line.points[0]
    seen_dir /= np.linalg.norm(seen_dir)
    rod = _Rod(
        guess.polarity,
        np.asarray(line.points[0], dtype=np.float64),
        -seen_dir,  # from the exit back into the clamp
        0.0,
        w_px,
    )
    block_half = 0.5 * guess.clamp_block_width_mm * frame.px_per_mm
    exit_a = _find_exit(diff, rod, w_px, block_half, search=(-3.0 * w_px, 3.0 * w_px))
    exit_seen = line.points[0] + exit_a * rod.direction
    ends = view.ideal_of_image(np.vstack([exit_seen, tangent.tip]))
    if direction @ (ends[1] - ends[0]) < 0:
        direction = -direction
    along = (ends - c0) @ direction
    base_i, tip_i = c0 + along[0] * direction, c0 + along[1] * direction
    length_px = float(np.hypot(*(tip_i - base_i)))
    scale = length_px / free_length_mm
    width_mm = float(np.median(march.widths)) / scale
    if abs(width_mm / robot_width_mm - 1.0) > WIDTH_TOLERANCE:
        raise CalibrationError(
            f"the robot found is {width_mm:.2f} mm {_WIDE} "
            f"({scale:.3f} px/mm), not {robot_width_mm:g} mm: check --free-length-mm and "
            "--robot-width-mm, and that the frame shows the straight robot"
        )
    du, dv = tip_i - base_i
    return dataclasses.replace(
        guess,
        base_u_px=float(base_i[0]),
        base_v_px=float(base_i[1]),
        roll_deg=math.degrees(image_angle(du, dv)),
        px_per_mm=scale,
        polarity=frame.polarity,
        rod_end=end.shape,
        straightness_px=stray,
        source=source,
    )


def _find_rod(image: NDArray[np.uint8]) -> _Rod:
    """The longest thin object standing out of the background, dark or light.

    On a copy about 240 px high, in the grey frame and (for colour frames) in each colour
    channel, each polarity's top-hat (closing minus image, image minus opening, with a
    kernel a tenth of the image, after removing thin lines of the other polarity) is
    thresholded at seven levels from the noise to its maximum; of the connected pieces
    that are long, thin and clear of the border, the longest is the robot (with its
    clamp).
    """
    h, w = image.shape[:2]
    channels = (
        [image]
        if image.ndim == 2
        else [np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8)]
    )
    if image.ndim == 3:
        channels += [np.ascontiguousarray(image[:, :, i]) for i in range(3)]
    f = max(1, int(round(min(h, w) / 240.0)))
    best: tuple[float, _Rod] | None = None
    at_border = False
    for chan in channels:
        found, border = _longest_piece(chan, f)
        at_border |= border
        if found is not None and (best is None or found[0] > best[0]):
            best = found
    if best is None:
        if at_border:
            raise CalibrationError(
                "the robot touches the image border: the zero-field frame must show all of it"
            )
        raise CalibrationError(
            "no robot found: no long thin object stands out of the background in this frame"
        )
    return best[1]


def _longest_piece(grey: NDArray[np.uint8], f: int) -> tuple[tuple[float, _Rod] | None, bool]:
    """The longest thin piece of one channel (see :func:`_find_rod`).

    Returns it (with its length), or None, and whether such a piece touched the border.
    """
    h, w = grey.shape
    small = cv2.resize(grey, (w // f, h // f), interpolation=cv2.INTER_AREA).astype(np.float32)
    sh, sw = small.shape
    k = max(5, (min(sh, sw) // 10) | 1)
    kernel = np.ones((k, k), np.uint8)
    thin = np.ones((3, 3), np.uint8)
    noise = float(np.median(np.abs(np.diff(small, axis=1)))) / 0.6745 / math.sqrt(2.0) + 0.5
    best: tuple[float, _Rod] | None = None
    at_border = False
    polarity: Literal["dark", "light"]
    for polarity in ("dark", "light"):
        # thin lines of the other polarity (a cutting mat's light lines beside a dark
        # robot) are removed first, so that the sheet between them is even
        if polarity == "dark":
            base = cv2.morphologyEx(small, cv2.MORPH_OPEN, thin)
            fgs = cv2.morphologyEx(base, cv2.MORPH_CLOSE, kernel) - base
        else:
            base = cv2.morphologyEx(small, cv2.MORPH_CLOSE, thin)
            fgs = base - cv2.morphologyEx(base, cv2.MORPH_OPEN, kernel)
        top = float(fgs.max())
        low = max(6.0 * noise, 0.1 * float(np.percentile(fgs, 99.9)))
        if top <= low:
            continue
        for level in np.geomspace(low, 0.9 * top, 7):
            mask = (fgs > level).astype(np.uint8)
            n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
            for i in range(1, n):
                x0, y0, bw, bh, area = (int(v) for v in stats[i])
                if area < 20 or max(bw, bh) < 0.15 * max(sh, sw):
                    continue
                vv, uu = np.nonzero(labels[y0 : y0 + bh, x0 : x0 + bw] == i)
                pts = np.stack([uu + x0, vv + y0], axis=-1).astype(np.float64) * f + 0.5 * (f - 1)
                c = pts.mean(axis=0)
                evals, evecs = np.linalg.eigh(np.cov((pts - c).T))
                direction = evecs[:, 1]
                along = (pts - c) @ direction
                across = (pts - c) @ np.array([-direction[1], direction[0]])
                extent = float(along.max() - along.min())
                mid = np.abs(along) < 0.25 * extent
                thick = float(np.ptp(across[mid])) + f if mid.sum() > 2 else extent
                if thick > extent / 8.0:
                    continue
                if x0 == 0 or y0 == 0 or x0 + bw >= sw or y0 + bh >= sh:
                    at_border = True
                    continue
                centre = c + 0.5 * (along.max() + along.min()) * direction
                rod = _Rod(polarity, centre, direction, 0.5 * extent, max(thick, 1.0))
                if best is None or extent > best[0]:
                    best = (extent, rod)
    return best, at_border


def _core(
    image: NDArray[np.uint8], rod: _Rod, pick: Literal["extreme", "axis"] = "extreme"
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """The robot's core: width (px), a point on its axis and the axis' direction.

    In sections along the middle of the piece, the robot is the run above 75 % of the
    section's peak (a shadow beside it is not as dark, a highlight not that wide); the
    median width, and the robust line through the runs' middles.
    """
    chan = _axis_map(image, rod, rod.width_px, pick)  # the robot bright, in any colour
    fg = foreground_map(chan, 2.0 * rod.width_px, 1.0, ratio=False)
    along = np.arange(-0.6, 0.6 + 1e-9, 0.02) * rod.half_length
    th = image_angle(*rod.direction)
    cu = rod.centre[0] + along * rod.direction[0]
    cv = rod.centre[1] + along * rod.direction[1]
    prof, offs = sample_sections(fg, cu, cv, np.full(along.size, th), 2.0 * rod.width_px + 4.0)
    widths, mids = [], []
    nu, nv = math.cos(th), -math.sin(th)
    for k, row in enumerate(prof):
        i = int(np.argmax(row))
        level = 0.75 * float(row[i])
        if level <= 0.0:
            continue
        lo = i
        while lo > 0 and row[lo - 1] > level:
            lo -= 1
        hi = i
        while hi < row.size - 1 and row[hi + 1] > level:
            hi += 1
        if lo == 0 or hi == row.size - 1:
            continue
        left = lo - (row[lo] - level) / (row[lo] - row[lo - 1])
        right = hi + (row[hi] - level) / (row[hi] - row[hi + 1])
        step = offs[1] - offs[0]
        widths.append((right - left) * step)
        off = offs[0] + 0.5 * (left + right) * step
        mids.append((cu[k] + off * nu, cv[k] + off * nv))
    if len(mids) < max(8, 0.5 * len(prof)):
        raise CalibrationError(
            "the robot is not straight: its middle cannot be followed along a line "
            "(a zero-field frame shows the straight robot)"
        )
    c, direction, stray = _robust_line(np.asarray(mids, dtype=np.float64))
    if stray > 2.4:  # px, a first look (the measured centreline is checked finer)
        raise CalibrationError(
            f"the robot is not straight: its middle strays {stray:.1f} px rms from a line "
            "(at most 2.4 px; a zero-field frame shows it straight)"
        )
    # the piece's middle, moved onto the core's axis
    c = c + float((rod.centre - c) @ direction) * direction
    return float(np.median(widths)), c, direction


def _robust_line(
    pts: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Total-least-squares line through points (n, 2), without those > 3 robust sd off.

    Returns a point on it, its unit direction and the robust rms distance of the points
    kept (1.4826 x the median absolute distance).
    """
    keep = np.ones(len(pts), bool)
    c, direction, spread = pts.mean(axis=0), np.array([1.0, 0.0]), 0.0
    for _ in range(3):
        c = pts[keep].mean(axis=0)
        _, _, vt = np.linalg.svd(pts[keep] - c)
        direction = vt[0]
        dist = (pts - c) @ np.array([-direction[1], direction[0]])
        spread = 1.4826 * float(np.median(np.abs(dist[keep]))) + 1e-6
        keep = np.abs(dist) <= 3.0 * spread
        if keep.sum() < 4:
            break
    return c, direction, spread


def _sheet_and_robot(
    image: NDArray[np.uint8], rod: _Rod, w_px: float, pick: Literal["extreme", "axis"] = "extreme"
) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.float64]]:
    """The frame as float (H, W, C), and the sheet's and the robot's median colours (C,).

    The sheet is sampled beside the middle of the robot (3 widths out, both sides), the
    robot on its axis there.
    """
    th = image_angle(*rod.direction)
    nu, nv = math.cos(th), -math.sin(th)
    a = np.linspace(-0.5, 0.5, 41) * rod.half_length
    cu, cv = rod.centre[0] + a * rod.direction[0], rod.centre[1] + a * rod.direction[1]
    img = image.astype(np.float32)
    if img.ndim == 2:
        img = img[:, :, None]

    def colour_at(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        vals = cv2.remap(
            img, u.astype(np.float32)[None, :], v.astype(np.float32)[None, :], cv2.INTER_LINEAR
        )
        return np.median(np.asarray(vals, dtype=np.float64).reshape(u.size, -1), axis=0)

    off = 3.0 * w_px + 2.0
    sheet = colour_at(
        np.concatenate([cu + off * nu, cu - off * nu]),
        np.concatenate([cv + off * nv, cv - off * nv]),
    )
    if pick == "axis":  # on the piece's axis
        return img, sheet, colour_at(cu, cv)
    # the robot: in each section across the piece, the pixel that differs most from the
    # sheet's colour (the piece found may be off its axis, widened by a shadow or a line
    # beside it)
    lat = np.arange(-w_px, w_px + 1e-9, 0.5)
    uu = (cu[:, None] + lat[None, :] * nu).astype(np.float32)
    vv = (cv[:, None] + lat[None, :] * nv).astype(np.float32)
    vals = np.asarray(cv2.remap(img, uu, vv, cv2.INTER_LINEAR), dtype=np.float64)
    vals = vals.reshape(a.size, lat.size, -1)
    score = ((vals - sheet[None, None, :]) ** 2).sum(axis=2)
    most = np.argmax(score, axis=1)
    robot = np.median(vals[np.arange(a.size), most], axis=0)
    return img, sheet, robot


def _difference_map(
    image: NDArray[np.uint8], rod: _Rod, w_px: float, pick: Literal["extreme", "axis"] = "extreme"
) -> NDArray[np.float32]:
    """How much each pixel differs from the sheet, in the robot's contrast (any colour).

    A clamp block stands out whether it is darker or lighter than the sheet.
    """
    img, sheet, robot = _sheet_and_robot(image, rod, w_px, pick)
    contrast = max(float(np.linalg.norm(robot - sheet)), 1.0)
    diff = np.sqrt(((img - sheet.astype(np.float32)) ** 2).sum(axis=2)) / np.float32(contrast)
    return np.asarray(diff, dtype=np.float32)


def _axis_map(
    image: NDArray[np.uint8], rod: _Rod, w_px: float, pick: Literal["extreme", "axis"] = "extreme"
) -> NDArray[np.float32]:
    """Each pixel projected on the sheet-to-robot colour axis: sheet 0, robot 1.

    Lines of the other polarity (a mat's light lines beside a dark robot) come out
    negative, a shadow in between.
    """
    img, sheet, robot = _sheet_and_robot(image, rod, w_px, pick)
    axis = robot - sheet
    norm2 = max(float(axis @ axis), 1.0)
    proj = (img - sheet.astype(np.float32)) @ (axis / norm2).astype(np.float32)
    return np.asarray(proj, dtype=np.float32)


def _find_exit(
    diff: NDArray[np.float32],
    rod: _Rod,
    w_px: float,
    block_half_px: float | None,
    *,
    search: tuple[float, float] | None = None,
) -> float:
    """Along-axis position (px from ``rod.centre``) of the clamp exit.

    Beside the robot (the median of four lines, on both sides) the difference from the
    sheet is high only on the clamp block; the end of the piece where it stays at the
    block's level for two widths is the clamp's, and the half-level crossing where the
    sides reach the block's level coming from the robot is its top edge. With
    ``block_half_px`` the lines run well out in the block (clear of a shadow); with
    ``search`` only that range of the axis is searched, the clamp toward positive
    positions.
    """
    th = image_angle(*rod.direction)
    nu, nv = math.cos(th), -math.sin(th)
    side = 0.5 * w_px + max(3.0, 0.4 * w_px)
    far = 1.6 * side
    if block_half_px is not None:
        side, far = max(side, 0.55 * block_half_px), max(far, 0.8 * block_half_px)
    step = 0.25
    if search is None:
        reach = rod.half_length + 6.0 * w_px
        lo_a, hi_a = -reach, reach
    else:
        lo_a, hi_a = search[0], search[1] + 4.0 * w_px
    a = np.arange(lo_a, hi_a + 1e-9, step)
    lines = []
    for off in (-far, -side, side, far):
        u = rod.centre[0] + a * rod.direction[0] + off * nu
        v = rod.centre[1] + a * rod.direction[1] + off * nv
        lines.append(sample(diff, u[None, :], v[None, :])[0])
    # the block stands out on both sides; a shadow or a highlight beside the robot
    # mostly on one: the lower of the two sides' means
    beside = np.minimum(0.5 * (lines[0] + lines[1]), 0.5 * (lines[2] + lines[3]))
    if search is None:
        ends = (a < -rod.half_length + w_px, a > rod.half_length - w_px)
        score = [float(np.median(beside[e])) for e in ends]
        clamp_side = int(np.argmax(score))
        block = score[clamp_side]
        if block < 0.3:
            raise CalibrationError(
                "no clamp found at either end of the robot (nothing beside it stands out "
                "of the background like a clamp block)"
            )
        row = beside if clamp_side == 1 else beside[::-1]
        start = a.size // 2
    else:
        # from the robot's side (negative) toward the clamp (positive positions)
        row = beside
        clamp_side = 1
        block = float(np.median(row[-int(3.0 * w_px / step) :]))
        if block < 0.3:
            raise CalibrationError("the clamp block's edge cannot be found beside the robot")
        start = 0
    run = max(8, int(2.0 * w_px / step))
    like = np.abs(row[start:] - block) < 0.35 * block
    if like.size < run:
        raise CalibrationError("the clamp block's edge cannot be found beside the robot")
    lasting = np.convolve(like.astype(np.int32), np.ones(run, np.int32), "valid") == run
    starts = np.flatnonzero(lasting)
    if starts.size == 0:
        raise CalibrationError("the clamp block's edge cannot be found beside the robot")
    j = start + int(starts[0])
    half = 0.5 * block
    while j > start and half < row[j - 1] < 1.35 * block:
        j -= 1
    p0, p1 = float(row[max(j - 1, 0)]), float(row[j])
    at = (j - 1) + (half - p0) / (p1 - p0) if p1 != p0 and j > 0 else float(j)
    return float(a[0] + at * step if clamp_side == 1 else a[-1] - at * step)


# ------------------------------------------------------------------------- boards
def _board_corners(image: NDArray[np.uint8], board: tuple[int, int]) -> NDArray[np.float32] | None:
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(grey, board, flags=flags)
    if not found:
        return None
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    refined = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), crit)
    return np.asarray(refined, dtype=np.float32)


def _board_points(board: tuple[int, int], square_mm: float) -> NDArray[np.float32]:
    cols, rows = board
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float32) * np.float32(square_mm)
    return np.hstack([grid, np.zeros((grid.shape[0], 1), np.float32)])


def calibrate_intrinsics(
    images: Sequence[NDArray[np.uint8]],
    *,
    board: tuple[int, int],
    square_mm: float,
    names: Sequence[str] | None = None,
) -> Intrinsics:
    """Intrinsics and lens distortion from checkerboard images.

    Parameters
    ----------
    images : sequence of uint8 images
        The board seen in different places and poses (at least 3 usable ones).
    board : (cols, rows)
        Inner corners of the board.
    square_mm : float
        Side of a square, mm.
    names : sequence of str, optional
        The images' names, for the error message.

    Raises
    ------
    CalibrationError
        Fewer than 3 images show the whole board, or the images differ in size.
    """
    if len(images) == 0:
        raise CalibrationError("no board images given")
    sizes = {im.shape[:2] for im in images}
    if len(sizes) != 1:
        raise CalibrationError(f"the board images differ in size: {sorted(sizes)}")
    obj = _board_points(board, square_mm)
    obj_pts, img_pts, missing = [], [], []
    for i, im in enumerate(images):
        corners = _board_corners(im, board)
        if corners is None:
            missing.append(names[i] if names else str(i))
            continue
        obj_pts.append(obj)
        img_pts.append(corners)
    if len(img_pts) < 3:
        raise CalibrationError(
            f"the {board[0]}x{board[1]} board is found in {len(img_pts)} of {len(images)} "
            f"images (at least 3 needed); not in: {', '.join(missing[:5])}"
        )
    h, w = images[0].shape[:2]
    rms, k, d, _, _ = cv2.calibrateCamera(obj_pts, img_pts, (w, h), None, None)
    return Intrinsics(
        camera_matrix=np.asarray(k, dtype=np.float64),
        distortion=tuple(float(x) for x in np.asarray(d).ravel()[:5]),
        reprojection_error_px=float(rms),
        images_used=len(img_pts),
    )


def refine_with_board(
    calibration: CameraCalibration,
    image: NDArray[np.uint8],
    *,
    board: tuple[int, int],
    square_mm: float,
) -> CameraCalibration:
    """The rig plane's homography from a board lying flat on the jig.

    The board gives the plane (tilt) and its scale; the calibration's base pixel and
    roll (from the zero-field frame) give the rig's origin and +y in it.

    Raises
    ------
    CalibrationError
        The board is not found, or the image is not the calibration's size.
    """
    if image.shape[:2] != (calibration.height_px, calibration.width_px):
        raise CalibrationError(
            f"the plane board image is {image.shape[1]} x {image.shape[0]} px, the "
            f"calibration {calibration.width_px} x {calibration.height_px} px"
        )
    corners = _board_corners(image, board)
    if corners is None:
        raise CalibrationError(f"the {board[0]}x{board[1]} board is not found in the plane image")
    k = np.asarray(calibration.camera_matrix, dtype=np.float64)
    d = calibration.distortion
    ideal = (
        undistort_pixels(corners.reshape(-1, 2), k, d) if d is not None else corners.reshape(-1, 2)
    )
    obj = _board_points(board, square_mm)[:, :2].astype(np.float64)
    h_board, _ = cv2.findHomography(obj, ideal, cv2.RANSAC, 1.0)
    if h_board is None:
        raise CalibrationError("the board's homography cannot be computed (degenerate corners)")
    # the rig's origin and +y in board coordinates, from the zero-field frame
    view = calibration.view
    base_ideal = np.array([calibration.base_u_px, calibration.base_v_px])
    ahead_ideal = view.ideal_of_rig([[0.0, 5.0]])[0]
    inv = np.linalg.inv(h_board)

    def to_board(p: NDArray[np.float64]) -> NDArray[np.float64]:
        q = inv @ np.array([p[0], p[1], 1.0])
        return np.asarray(q[:2] / q[2], dtype=np.float64)

    o, ahead = to_board(base_ideal), to_board(ahead_ideal)
    ey = (ahead - o) / np.linalg.norm(ahead - o)
    ex = np.array([ey[1], -ey[0]])
    t = np.array([[ex[0], ey[0], o[0]], [ex[1], ey[1], o[1]], [0.0, 0.0, 1.0]])
    h_rig = h_board @ t
    if np.linalg.det(h_rig[:2, :2]) > 0:  # the rig's +x must be to the right of +y (seen)
        t[:2, 0] *= -1.0
        h_rig = h_board @ t
    h_rig /= h_rig[2, 2]
    refined = dataclasses.replace(calibration, homography=_matrix(h_rig))
    v = refined.view
    base = v.ideal_of_rig([[0.0, 0.0]])[0]
    return dataclasses.replace(
        refined,
        base_u_px=float(base[0]),
        base_v_px=float(base[1]),
        roll_deg=math.degrees(v.roll_rad),
        px_per_mm=v.px_per_mm,
        source=(calibration.source + " + plane board").strip(),
    )


def similarity_of(calibration: CameraCalibration) -> NDArray[np.float64]:
    """The plane-to-image similarity of the base pixel, roll and scale (3 x 3)."""
    return similarity_homography(
        calibration.base_u_px,
        calibration.base_v_px,
        math.radians(calibration.roll_deg),
        calibration.px_per_mm,
    )
