"""Messages <-> arrays: the one place where amscr_msgs fields meet the core's numbers.

Angles in rad, fields in A/m, currents in A, positions in m (Posture) or mm
(TipMeasurement), as the .msg files say.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
from amscr_msgs.msg import CoilCurrents, FieldRequest, FieldState, Posture, TipMeasurement
from builtin_interfaces.msg import Time
from numpy.typing import NDArray

Array = NDArray[np.float64]


def stamp_from_ns(t_ns: int) -> Time:
    """builtin_interfaces/Time from nanoseconds."""
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def ns_from_stamp(stamp: Time) -> int:
    """Nanoseconds from builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def field_request(
    magnitude_a_per_m: float, direction_rad: float, stamp: Time, frame_id: str = "rig"
) -> FieldRequest:
    msg = FieldRequest()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.magnitude_a_per_m = float(magnitude_a_per_m)
    msg.direction_rad = float(direction_rad)
    return msg


def field_state(
    field_a_per_m: Array,
    magnitude: float,
    direction_rad: float,
    stamp: Time,
    frame_id: str = "rig",
) -> FieldState:
    msg = FieldState()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.field_a_per_m.x, msg.field_a_per_m.y, msg.field_a_per_m.z = (
        float(v) for v in field_a_per_m
    )
    msg.magnitude_a_per_m = float(magnitude)
    msg.direction_rad = float(direction_rad)
    return msg


def coil_currents(state: Any, stamp: Time, state_code: int, frame_id: str = "rig") -> CoilCurrents:
    """CoilCurrents from a :class:`amscr_ros.rig.driver.DriverState`."""
    msg = CoilCurrents()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.state = int(state_code)
    msg.requested_a = [float(v) for v in state.requested_a]
    msg.commanded_a = [float(v) for v in state.commanded_a]
    msg.measured_a = [float(v) for v in state.measured_a]
    msg.saturated = bool(state.saturated)
    msg.saturation_scale = float(state.saturation_scale)
    msg.watchdog_tripped = bool(state.watchdog_tripped)
    msg.fault = str(state.fault or "")
    return msg


def posture(
    theta: Array,
    shape_xy_m: Array,
    *,
    stamp: Time,
    branch: int,
    stable: bool,
    margin: float,
    magnitude_a_per_m: float,
    direction_rad: float,
    snapped: bool = False,
    frame_id: str = "rig",
) -> Posture:
    """Posture from the core's angles (n,) and centreline points (n + 1, 2)."""
    msg = Posture()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.segment_angles_rad = np.asarray(theta, dtype=np.float64).tolist()
    msg.tip_angle_rad = float(theta[-1])
    msg.shape_x_m = np.asarray(shape_xy_m[:, 0], dtype=np.float64).tolist()
    msg.shape_y_m = np.asarray(shape_xy_m[:, 1], dtype=np.float64).tolist()
    msg.branch = int(branch)
    msg.stable = bool(stable)
    msg.stability_margin = float(margin)
    msg.field_magnitude_a_per_m = float(magnitude_a_per_m)
    msg.field_direction_rad = float(direction_rad)
    msg.snapped = bool(snapped)
    return msg


def posture_shape(msg: Posture) -> Array:
    """(k, 2) centreline points (m) of a Posture."""
    return np.column_stack(
        [np.asarray(msg.shape_x_m, dtype=np.float64), np.asarray(msg.shape_y_m, dtype=np.float64)]
    )


def line_strip_marker(
    points_xy_m: Array,
    *,
    stamp: Time,
    frame_id: str = "rig",
    ns: str = "",
    marker_id: int = 0,
    width_m: float = 1e-3,
    rgba: tuple[float, float, float, float] = (0.1, 0.8, 0.2, 1.0),
    out: Any = None,
) -> Any:
    """visualization_msgs/Marker LINE_STRIP through the (k, 2) points (m) in the plane z = 0.

    ``width_m`` is the line width (``scale.x``, m); ``rgba`` the colour, each 0..1. The
    marker never expires (``lifetime`` 0); publishing it again with the same ``ns`` and
    ``marker_id`` replaces it.

    ``out``: a marker made by this function with as many points, updated in place and
    returned (stamp, colour, point coordinates; the rest is kept). About 10x cheaper than
    a new message (for a publisher at a high rate: rclpy serializes at ``publish``, so
    the object may be reused at once).
    """
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker

    pts = np.asarray(points_xy_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points_xy_m must be a (k, 2) array of metres, got shape {pts.shape}")
    if out is not None and len(out.points) == pts.shape[0]:
        out.header.stamp = stamp
        out.color.r, out.color.g, out.color.b, out.color.a = (float(v) for v in rgba)
        for point, (x, y) in zip(out.points, pts.tolist(), strict=True):
            point.x, point.y = x, y
        return out
    msg = Marker()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.ns = ns
    msg.id = int(marker_id)
    msg.type = Marker.LINE_STRIP
    msg.action = Marker.ADD
    msg.pose.orientation.w = 1.0
    msg.scale.x = float(width_m)
    msg.color.r, msg.color.g, msg.color.b, msg.color.a = (float(v) for v in rgba)
    msg.points = [Point(x=x, y=y, z=0.0) for x, y in pts.tolist()]
    return msg


def tip_measurement(result: Any, header: Any) -> TipMeasurement:
    """TipMeasurement from a :class:`amscr_ros.vision.tip.TipResult` and the image header."""
    msg = TipMeasurement()
    msg.header = header
    msg.valid = bool(result.valid)
    msg.reason = str(result.reason or "")
    nan = float("nan")
    msg.tip_angle_rad = float(result.tip_angle_rad) if result.valid else nan
    msg.tip_x_mm = float(result.tip_x_mm) if result.valid else nan
    msg.tip_y_mm = float(result.tip_y_mm) if result.valid else nan
    msg.confidence = float(result.confidence) if result.valid else 0.0
    return msg


# ------------------------------------------------------------------------ camera
_IMAGE_CHANNELS = {
    "mono8": 1,
    "8UC1": 1,
    "bgr8": 3,
    "rgb8": 3,
    "8UC3": 3,
    "bgra8": 4,
    "rgba8": 4,
    "8UC4": 4,
}
"""8-bit encodings the tracker can read, with their channel counts.

Names as in sensor_msgs/image_encodings.
"""


def image_mono8(image: NDArray[np.uint8], stamp: Time, frame_id: str = "camera") -> Any:
    """sensor_msgs/Image (mono8) from a (H, W) uint8 frame."""
    import array

    from sensor_msgs.msg import Image

    img = np.ascontiguousarray(image, dtype=np.uint8)
    if img.ndim != 2:
        raise ValueError(f"image must be a (H, W) uint8 array for mono8, got shape {img.shape}")
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding = "mono8"
    msg.is_bigendian = 0
    msg.step = int(img.shape[1])
    msg.data = array.array("B", img.tobytes())
    return msg


def image_array(msg: Any) -> tuple[NDArray[np.uint8] | None, str]:
    """The pixels of a sensor_msgs/Image as (H, W) or (H, W, C) uint8 (BGR order), or None and why.

    Reads 8-bit mono, BGR(A) and RGB(A) (RGB is reordered to BGR, as OpenCV expects);
    any other encoding, an empty frame or a buffer shorter than ``step * height`` gives
    None and a one-line reason. Never raises for a bad message.
    """
    enc = str(msg.encoding)
    channels = _IMAGE_CHANNELS.get(enc)
    if channels is None:
        return None, f"unsupported image encoding {enc!r}; supported: {', '.join(_IMAGE_CHANNELS)}"
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h == 0 or w == 0:
        return None, f"empty image ({w} x {h} px)"
    if step < w * channels:
        return None, f"image step {step} B is less than width {w} x {channels} channel(s)"
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size < step * h:
        return None, f"image data has {buf.size} B, expected step x height = {step * h} B"
    rows = buf[: step * h].reshape(h, step)[:, : w * channels]
    img = rows.reshape(h, w) if channels == 1 else rows.reshape(h, w, channels)
    if enc in ("rgb8", "rgba8"):
        img = img[..., [2, 1, 0]] if channels == 3 else img[..., [2, 1, 0, 3]]
    return np.ascontiguousarray(img), ""


def compressed_image_array(msg: Any) -> tuple[NDArray[np.uint8] | None, str]:
    """Decode a sensor_msgs/CompressedImage (JPEG, PNG, ...) with OpenCV, or None and why."""
    import cv2

    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size == 0:
        return None, f"empty compressed image (format {str(msg.format)!r})"
    try:
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    except cv2.error as err:  # corrupt headers can raise instead of returning None
        return (
            None,
            f"compressed image (format {str(msg.format)!r}) failed to decode: {str(err).strip()}",
        )
    if img is None:
        return (
            None,
            f"compressed image (format {str(msg.format)!r}, {buf.size} B) failed to decode",
        )
    if img.dtype != np.uint8:
        return None, f"compressed image decodes to {img.dtype}, expected 8-bit"
    return cast(NDArray[np.uint8], img), ""  # its dtype checked just above


def camera_info(info: dict[str, Any], stamp: Time, frame_id: str = "camera") -> Any:
    """sensor_msgs/CameraInfo from :func:`amscr_ros.rig.camera.camera_info`'s dict."""
    from sensor_msgs.msg import CameraInfo

    msg = CameraInfo()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(info["width"]), int(info["height"])
    msg.distortion_model = str(info["distortion_model"])
    msg.d = [float(v) for v in np.asarray(info["d"], dtype=np.float64).ravel()]
    msg.k = [float(v) for v in np.asarray(info["k"], dtype=np.float64).ravel()]
    msg.r = [float(v) for v in np.asarray(info["r"], dtype=np.float64).ravel()]
    msg.p = [float(v) for v in np.asarray(info["p"], dtype=np.float64).ravel()]
    return msg
