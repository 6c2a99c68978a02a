"""Messages <-> arrays for the nodes: the builders of :mod:`amscr_ros.bags.builders` in rclpy.

The field layout of every message lives in :mod:`amscr_ros.bags.builders` (ROS-free, the
same builders make the offline rosbags messages); this module only supplies the rclpy
factory (:func:`rclpy_message`) and keeps the signatures the nodes call, with
``builtin_interfaces/Time`` stamps and the core's objects (a DriverState, a TipResult, a
camera-info dict).

Angles in rad, fields in A/m, currents in A, positions in m (Posture) or mm
(TipMeasurement), as the .msg files say.
"""

from __future__ import annotations

import array
import importlib
from typing import Any, cast

import numpy as np
from builtin_interfaces.msg import Time
from numpy.typing import NDArray

from amscr_ros.bags import builders as B

Array = NDArray[np.float64]

_SMALL = 256  # sequences up to this many numbers are handed to rclpy as lists
_CLASSES: dict[str, type] = {}
_FIELD_TYPES: dict[type, dict[str, str]] = {}
_OCTETS: dict[type, frozenset[str]] = {}
_TYPECODES = {
    "double": "d",
    "float": "f",
    "int8": "b",
    "uint8": "B",
    "octet": "B",
    "int16": "h",
    "uint16": "H",
    "int32": "i",
    "uint32": "I",
    "int64": "q",
    "uint64": "Q",
}


class MessageTypeError(ValueError):
    """A message type name that no installed ROS package provides."""


def message_class(msgtype: str) -> type:
    """The rclpy message class of a rosbag2 type name (``pkg/msg/Name``), cached.

    Raises
    ------
    MessageTypeError
        Not ``pkg/msg/Name``, or its package is not importable.
    """
    cls = _CLASSES.get(msgtype)
    if cls is None:
        try:
            pkg, kind, name = msgtype.split("/")
            cls = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
            types = dict(cls.get_fields_and_field_types())
        except (ValueError, ImportError, AttributeError) as err:
            raise MessageTypeError(f"message type {msgtype!r} is not importable: {err}") from err
        _FIELD_TYPES[cls] = types
        _OCTETS[cls] = frozenset(name for name, kind in types.items() if kind == "octet")
        _CLASSES[msgtype] = cls
    return cls


def _rclpy_array(kind: str, value: NDArray[Any]) -> Any:
    """A numpy array in the form rclpy's setter of a field of type ``kind`` takes."""
    if not kind.startswith("sequence<"):
        return value  # a fixed-size array: rclpy keeps those as numpy arrays
    if value.size <= _SMALL:
        return value.tolist()  # cheaper than an array.array for a few numbers
    element = kind[len("sequence<") :].split(",")[0].rstrip(">").strip()
    code = _TYPECODES.get(element)
    if code is None:
        return value.tolist()
    out = array.array(code)
    flat = np.ascontiguousarray(value, dtype=np.dtype(code)).reshape(-1)
    out.frombytes(flat.view(np.uint8).data)
    return out


def rclpy_message(msgtype: str, /, **fields: Any) -> Any:
    """The builders' factory for rclpy: a message of ``msgtype`` with these fields.

    The message is constructed with its defaults and the fields are set on it; a nested
    message given as a dict fills the nested message in place. Numeric arrays become what
    rclpy's setters take (``array.array`` for sequences, numpy for fixed-size arrays); an
    int for a ``byte`` field becomes one byte.
    """
    msg = (_CLASSES.get(msgtype) or message_class(msgtype))()
    _fill(msg, fields)
    return msg


def _fill(msg: Any, fields: dict[str, Any]) -> None:
    cls = type(msg)
    types = _FIELD_TYPES.get(cls)
    if types is None:
        message_class(f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}")
        types = _FIELD_TYPES[cls]
    for name, value in fields.items():
        if type(value) is dict:
            _fill(getattr(msg, name), value)
            continue
        if isinstance(value, np.ndarray):
            value = _rclpy_array(types[name], value)
        elif type(value) is list and value and type(value[0]) is dict:
            element = types[name][len("sequence<") :].split(",")[0].rstrip(">").strip()
            pkg, _, type_name = element.partition("/")
            item_cls = message_class(f"{pkg}/msg/{type_name}")
            if all(type(v) in (int, float, str, bool) for v in value[0].values()):
                value = [item_cls(**item_fields) for item_fields in value]  # flat: direct
            else:
                items = []
                for item_fields in value:
                    item = item_cls()
                    _fill(item, item_fields)
                    items.append(item)
                value = items
        elif type(value) is int and name in _OCTETS[cls]:
            value = bytes([value])
        setattr(msg, name, value)


def stamp_from_ns(t_ns: int) -> Time:
    """builtin_interfaces/Time from nanoseconds."""
    return B.time(rclpy_message, t_ns)


def ns_from_stamp(stamp: Time) -> int:
    """Nanoseconds from builtin_interfaces/Time (or a header, or a stamped message)."""
    return B.stamp_ns(stamp)


def field_request(
    magnitude_a_per_m: float, direction_rad: float, stamp: Time, frame_id: str = "rig"
) -> Any:
    """amscr_msgs/FieldRequest: |H| (A/m), phi (rad)."""
    return B.field_request(
        rclpy_message, stamp, magnitude_a_per_m, direction_rad, frame_id=frame_id
    )


def field_state(
    field_a_per_m: Array,
    magnitude: float,
    direction_rad: float,
    stamp: Time,
    frame_id: str = "rig",
) -> Any:
    """amscr_msgs/FieldState: the field vector (3,) in A/m, |H| and phi (rad)."""
    return B.field_state(
        rclpy_message,
        stamp,
        magnitude,
        direction_rad,
        field_a_per_m=field_a_per_m,
        frame_id=frame_id,
    )


def coil_currents(state: Any, stamp: Time, state_code: int, frame_id: str = "rig") -> Any:
    """amscr_msgs/CoilCurrents from a :class:`amscr_ros.rig.driver.DriverState`."""
    return B.coil_currents(
        rclpy_message,
        stamp,
        requested=state.requested_a,
        commanded=state.commanded_a,
        measured=state.measured_a,
        state=state_code,
        saturated=state.saturated,
        saturation_scale=state.saturation_scale,
        watchdog_tripped=state.watchdog_tripped,
        fault=state.fault or "",
        frame_id=frame_id,
    )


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
) -> Any:
    """amscr_msgs/Posture from the core's angles (n,) and centreline points (n + 1, 2)."""
    shape = np.asarray(shape_xy_m, dtype=np.float64)
    return B.posture(
        rclpy_message,
        stamp,
        theta,
        shape_x=shape[:, 0],
        shape_y=shape[:, 1],
        branch=branch,
        stable=stable,
        stability_margin=margin,
        field_magnitude=magnitude_a_per_m,
        field_direction=direction_rad,
        snapped=snapped,
        frame_id=frame_id,
    )


posture_shape = B.posture_shape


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

    See :func:`amscr_ros.bags.builders.line_strip_marker` (``out`` updates a marker of as
    many points in place, about 10x cheaper than a new one).
    """
    return B.line_strip_marker(
        rclpy_message,
        stamp,
        points_xy_m,
        ns=ns,
        marker_id=marker_id,
        width_m=width_m,
        rgba=rgba,
        frame_id=frame_id,
        out=out,
    )


def tip_measurement(result: Any, header: Any) -> Any:
    """amscr_msgs/TipMeasurement of a :class:`amscr_ros.vision.TipResult` and its image header."""
    return B.tip_measurement_of(rclpy_message, header.stamp, result, frame_id=header.frame_id)


def experiment_event(
    stamp: Time, kind: int, experiment: str, phase: str = "", **fields: Any
) -> Any:
    """amscr_msgs/ExperimentEvent (see :func:`amscr_ros.bags.builders.experiment_event`)."""
    return B.experiment_event(rclpy_message, stamp, kind, experiment, phase, **fields)


def diagnostic_array(stamp: Time, statuses: Any) -> Any:
    """diagnostic_msgs/DiagnosticArray (see :func:`amscr_ros.bags.builders.diagnostic_array`)."""
    return B.diagnostic_array(rclpy_message, stamp, statuses)


# ------------------------------------------------------------------------ camera


def image_mono8(image: NDArray[np.uint8], stamp: Time, frame_id: str = "camera") -> Any:
    """sensor_msgs/Image (mono8) from a (H, W) uint8 frame."""
    return B.image_mono8(rclpy_message, stamp, image, frame_id=frame_id)


def image_bgr8(image: NDArray[np.uint8], stamp: Time, frame_id: str = "camera") -> Any:
    """sensor_msgs/Image (bgr8) from a (H, W, 3) uint8 BGR frame."""
    return B.image_bgr8(rclpy_message, stamp, image, frame_id=frame_id)


IMAGE_BUILDERS = {"mono8": image_mono8, "bgr8": image_bgr8}
"""The Image builders by encoding (what a camera node publishes)."""

image_array = B.image_array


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
    return cast(NDArray[np.uint8], img), ""


def camera_info(info: dict[str, Any], stamp: Time, frame_id: str = "camera") -> Any:
    """sensor_msgs/CameraInfo from :func:`amscr_ros.rig.camera.camera_info`'s dict."""
    return B.camera_info(
        rclpy_message,
        stamp,
        width=info["width"],
        height=info["height"],
        k=info["k"],
        d=info["d"],
        r=info["r"],
        p=info["p"],
        distortion_model=info["distortion_model"],
        frame_id=frame_id,
    )
