"""One family of message builders for both bindings: rosbags (offline) and rclpy (nodes).

Each builder turns plain values (SI units, rad, A/m, ns) into a message of one of the
graph's types, through a *factory* ``new(msgtype, **fields) -> message`` that knows the
binding:

- :func:`amscr_ros.bags.types.make_message` builds rosbags typestore messages (offline:
  synthetic bags, salvage, tests); the ``make_*`` functions of
  :mod:`amscr_ros.bags.types` are these builders bound to it;
- :func:`amscr_ros.nodes.convert.rclpy_message` builds rclpy messages;
  :mod:`amscr_ros.nodes.convert` binds the builders to it for the nodes.

So the field layout of every message (which field holds what, in which unit, the
in-plane field vector, the NaN of an invalid measurement, the camera matrices) is
written once, here, and the module needs no ROS.

What a factory receives: ``msgtype`` as ``pkg/msg/Name``; scalars as Python ``float``,
``int``, ``bool`` or ``str``; numeric arrays as 1-D numpy arrays of the field's dtype
(float64, or uint8 for image data); a nested message as a ``dict`` of its fields (the
factory knows the nested type from the field) or as a message of the binding; a sequence
of messages as a list of such dicts. Fields not given keep the type's defaults. (Nested
dicts let rclpy fill the nested messages its constructor makes anyway, instead of
building them twice.)

A *stamp* is either an integer time in ns (>= 0) or a ``builtin_interfaces/msg/Time``
of the binding (an rclpy node's ``clock.now().to_msg()``), used as it is.

The builders check the structure (array lengths, image layout, times that fit
``builtin_interfaces/Time``) and raise :class:`~amscr_ros.bags.errors.BagInputError`;
they do not judge the physics (a negative field magnitude is a well-formed request that
the coil driver refuses).

The readers at the end (:func:`stamp_ns`, :func:`image_array`, :func:`posture_shape`)
work on messages of either binding.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.bags.errors import BagInputError

MSG_PACKAGE = "amscr_msgs"
"""ROS package of our message types (``amscr_msgs/msg/<Name>``)."""

MARKER_LINE_STRIP = 4
"""``visualization_msgs/msg/Marker.LINE_STRIP``."""
MARKER_ADD = 0
"""``visualization_msgs/msg/Marker.ADD``."""

IDENTITY_3X3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

NS_PER_S = 1_000_000_000


class Factory(Protocol):
    """``new(msgtype, **fields) -> message`` of one binding (see the module docstring)."""

    def __call__(self, msgtype: str, /, **fields: Any) -> Any: ...


Stamp = Any
"""An int time in ns, or a ``builtin_interfaces/msg/Time`` of the binding."""


def _floats(values: ArrayLike, name: str, size: int | None = None) -> NDArray[np.float64]:
    array = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    if size is not None and array.size != size:
        raise BagInputError(f"{name}: expected {size} values, got {array.size}")
    return array


# --------------------------------------------------------------------------- stamps


def check_ns(t_ns: Any, name: str = "t_ns") -> int:
    """``t_ns`` as an int in [0, 2**63) ns, or BagInputError naming it."""
    if isinstance(t_ns, bool) or not isinstance(t_ns, (int, np.integer)):
        raise BagInputError(f"{name} must be an integer number of ns, got {t_ns!r}")
    value = int(t_ns)
    if not 0 <= value < 2**63:
        raise BagInputError(f"{name} must be in [0, 2**63) ns, got {value}")
    return value


def time(new: Factory, t_ns: int) -> Any:
    """``builtin_interfaces/msg/Time`` of a time in ns (>= 0, int32 seconds)."""
    return new("builtin_interfaces/msg/Time", **_time_fields(t_ns))


def _time_fields(t_ns: int) -> dict[str, int]:
    value = check_ns(t_ns)
    sec, nanosec = divmod(value, NS_PER_S)
    if sec >= 2**31:
        raise BagInputError(f"t_ns={value} does not fit builtin_interfaces/Time (int32 seconds)")
    return {"sec": sec, "nanosec": nanosec}


def _stamp(stamp: Stamp) -> Any:
    """A stamp as a field value: the fields of a Time from ns, or the binding's Time."""
    if isinstance(stamp, (int, np.integer)) and not isinstance(stamp, bool):
        return _time_fields(int(stamp))
    if not (hasattr(stamp, "sec") and hasattr(stamp, "nanosec")):
        raise BagInputError(
            f"stamp must be a time in ns or a builtin_interfaces/Time, got {stamp!r}"
        )
    return stamp


def _header(stamp: Stamp, frame_id: str) -> dict[str, Any]:
    return {"stamp": _stamp(stamp), "frame_id": str(frame_id)}


def header(new: Factory, stamp: Stamp, frame_id: str = "") -> Any:
    """``std_msgs/msg/Header`` with a stamp and a frame id."""
    return new("std_msgs/msg/Header", **_header(stamp, frame_id))


def stamp_ns(msg: Any) -> int:
    """The stamp of a Time, a Header, or a message with a ``header``, in ns."""
    header_or_time = getattr(msg, "header", msg)
    stamp = getattr(header_or_time, "stamp", header_or_time)
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


# --------------------------------------------------------------------------- amscr_msgs


def field_request(
    new: Factory, stamp: Stamp, magnitude: float, direction: float, *, frame_id: str = ""
) -> Any:
    """``amscr_msgs/msg/FieldRequest``: |H| in A/m and direction phi in rad."""
    return new(
        f"{MSG_PACKAGE}/msg/FieldRequest",
        header=_header(stamp, frame_id),
        magnitude_a_per_m=float(magnitude),
        direction_rad=float(direction),
    )


def field_state(
    new: Factory,
    stamp: Stamp,
    magnitude: float,
    direction: float,
    *,
    field_a_per_m: ArrayLike | None = None,
    frame_id: str = "",
) -> Any:
    """``amscr_msgs/msg/FieldState``.

    Parameters
    ----------
    magnitude, direction : float
        |H| (A/m) and phi (rad) of the field.
    field_a_per_m : array-like, shape (3,), optional
        The field vector (A/m), e.g. from the measured currents; default the in-plane
        field H = |H| (-sin phi, cos phi, 0).
    """
    mag, phi = float(magnitude), float(direction)
    if field_a_per_m is None:
        vector = [-mag * math.sin(phi), mag * math.cos(phi), 0.0]
    else:
        vector = _floats(field_a_per_m, "field_a_per_m", 3).tolist()
    return new(
        f"{MSG_PACKAGE}/msg/FieldState",
        header=_header(stamp, frame_id),
        field_a_per_m={"x": vector[0], "y": vector[1], "z": vector[2]},
        magnitude_a_per_m=mag,
        direction_rad=phi,
    )


def coil_currents(
    new: Factory,
    stamp: Stamp,
    *,
    requested: ArrayLike = (0.0, 0.0, 0.0),
    commanded: ArrayLike = (0.0, 0.0, 0.0),
    measured: ArrayLike = (0.0, 0.0, 0.0),
    state: int = 1,
    saturated: bool = False,
    saturation_scale: float = 1.0,
    watchdog_tripped: bool = False,
    fault: str = "",
    frame_id: str = "",
) -> Any:
    """``amscr_msgs/msg/CoilCurrents``: three currents per kind in A (x, y, z coil pairs)."""
    return new(
        f"{MSG_PACKAGE}/msg/CoilCurrents",
        header=_header(stamp, frame_id),
        state=int(state),
        requested_a=_floats(requested, "requested", 3),
        commanded_a=_floats(commanded, "commanded", 3),
        measured_a=_floats(measured, "measured", 3),
        saturated=bool(saturated),
        saturation_scale=float(saturation_scale),
        watchdog_tripped=bool(watchdog_tripped),
        fault=str(fault or ""),
    )


def posture(
    new: Factory,
    stamp: Stamp,
    segment_angles: ArrayLike,
    *,
    tip_angle: float | None = None,
    shape_x: ArrayLike = (),
    shape_y: ArrayLike = (),
    branch: int = 0,
    stable: bool = True,
    stability_margin: float = 0.0,
    field_magnitude: float = 0.0,
    field_direction: float = 0.0,
    snapped: bool = False,
    frame_id: str = "",
) -> Any:
    """``amscr_msgs/msg/Posture``.

    Parameters
    ----------
    segment_angles : array-like, shape (n,)
        Absolute segment angles theta_i in rad (may be empty).
    tip_angle : float, optional
        Tip angle in rad; default the last segment angle (0 when there is none).
    shape_x, shape_y : array-like, shape (k,)
        Centreline points in m.
    field_magnitude, field_direction : float
        The field (A/m, rad) this posture is the answer to.
    """
    angles = _floats(segment_angles, "segment_angles")
    xs, ys = _floats(shape_x, "shape_x"), _floats(shape_y, "shape_y")
    if xs.size != ys.size:
        raise BagInputError(
            f"shape_x and shape_y must have the same length, got {xs.size} and {ys.size}"
        )
    if tip_angle is None:
        tip_angle = float(angles[-1]) if angles.size else 0.0
    return new(
        f"{MSG_PACKAGE}/msg/Posture",
        header=_header(stamp, frame_id),
        segment_angles_rad=angles,
        tip_angle_rad=float(tip_angle),
        shape_x_m=xs,
        shape_y_m=ys,
        branch=int(branch),
        stable=bool(stable),
        stability_margin=float(stability_margin),
        field_magnitude_a_per_m=float(field_magnitude),
        field_direction_rad=float(field_direction),
        snapped=bool(snapped),
    )


def tip_measurement(
    new: Factory,
    stamp: Stamp,
    tip_angle: float,
    *,
    valid: bool = True,
    reason: str = "",
    tip_x_mm: float = 0.0,
    tip_y_mm: float = 0.0,
    confidence: float = 1.0,
    frame_id: str = "camera",
) -> Any:
    """``amscr_msgs/msg/TipMeasurement``: tip angle in rad, tip position in mm."""
    return new(
        f"{MSG_PACKAGE}/msg/TipMeasurement",
        header=_header(stamp, frame_id),
        valid=bool(valid),
        reason=str(reason or ""),
        tip_angle_rad=float(tip_angle),
        tip_x_mm=float(tip_x_mm),
        tip_y_mm=float(tip_y_mm),
        confidence=float(confidence),
    )


def tip_measurement_of(
    new: Factory, stamp: Stamp, result: Any, *, frame_id: str = "camera"
) -> Any:
    """``amscr_msgs/msg/TipMeasurement`` of a :class:`amscr_ros.vision.TipResult`.

    An invalid result has NaN angle and position, confidence 0 and its reason.
    """
    if result.valid:
        return tip_measurement(
            new,
            stamp,
            result.tip_angle_rad,
            reason=result.reason or "",
            tip_x_mm=result.tip_x_mm,
            tip_y_mm=result.tip_y_mm,
            confidence=result.confidence,
            frame_id=frame_id,
        )
    nan = math.nan
    return tip_measurement(
        new,
        stamp,
        nan,
        valid=False,
        reason=result.reason or "",
        tip_x_mm=nan,
        tip_y_mm=nan,
        confidence=0.0,
        frame_id=frame_id,
    )


def experiment_event(
    new: Factory,
    stamp: Stamp,
    kind: int,
    experiment: str,
    phase: str = "",
    *,
    step_index: int = 0,
    repeat_index: int = 0,
    target_magnitude: float = 0.0,
    target_direction: float = 0.0,
    detail: str = "",
    frame_id: str = "",
) -> Any:
    """``amscr_msgs/msg/ExperimentEvent``; ``kind`` is one of its KIND_* constants."""
    return new(
        f"{MSG_PACKAGE}/msg/ExperimentEvent",
        header=_header(stamp, frame_id),
        kind=int(kind),
        experiment=str(experiment),
        phase=str(phase),
        step_index=int(step_index),
        repeat_index=int(repeat_index),
        target_magnitude_a_per_m=float(target_magnitude),
        target_direction_rad=float(target_direction),
        detail=str(detail),
    )


# --------------------------------------------------------------------------- sensors


def image_mono8(new: Factory, stamp: Stamp, pixels: ArrayLike, *, frame_id: str = "camera") -> Any:
    """``sensor_msgs/msg/Image`` (mono8) from a 2-D uint8 array of shape (height, width)."""
    image = np.asarray(pixels)
    if image.ndim != 2 or image.dtype != np.uint8:
        raise BagInputError(
            f"pixels must be a 2-D uint8 array (mono8), got shape {image.shape} "
            f"dtype {image.dtype}"
        )
    return _image(new, stamp, image, "mono8", frame_id)


def image_bgr8(new: Factory, stamp: Stamp, pixels: ArrayLike, *, frame_id: str = "camera") -> Any:
    """``sensor_msgs/msg/Image`` (bgr8) from a uint8 array of shape (height, width, 3), BGR."""
    image = np.asarray(pixels)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise BagInputError(
            f"pixels must be a (height, width, 3) uint8 array (bgr8), got shape {image.shape} "
            f"dtype {image.dtype}"
        )
    return _image(new, stamp, image, "bgr8", frame_id)


def _image(
    new: Factory, stamp: Stamp, image: NDArray[np.uint8], encoding: str, frame_id: str
) -> Any:
    height, width = image.shape[:2]
    channels = 1 if image.ndim == 2 else int(image.shape[2])
    return new(
        "sensor_msgs/msg/Image",
        header=_header(stamp, frame_id),
        height=int(height),
        width=int(width),
        encoding=encoding,
        is_bigendian=0,
        step=int(width) * channels,
        data=np.ascontiguousarray(image).reshape(-1),
    )


def pinhole_k(fx: float, fy: float, cx: float, cy: float) -> tuple[float, ...]:
    """The 3x3 camera matrix K (row-major) of a pinhole camera, pixels."""
    return (float(fx), 0.0, float(cx), 0.0, float(fy), float(cy), 0.0, 0.0, 1.0)


def camera_info(
    new: Factory,
    stamp: Stamp,
    *,
    width: int,
    height: int,
    k: ArrayLike,
    d: ArrayLike = (),
    r: ArrayLike = IDENTITY_3X3,
    p: ArrayLike | None = None,
    distortion_model: str = "plumb_bob",
    frame_id: str = "camera",
) -> Any:
    """``sensor_msgs/msg/CameraInfo``.

    Parameters
    ----------
    width, height : int
        Image size, px.
    k : array-like, (9,) or (3, 3)
        Camera matrix, px.
    d : array-like
        Distortion coefficients of ``distortion_model``.
    r : array-like, (9,)
        Rectification rotation (identity).
    p : array-like, (12,), optional
        Projection matrix; default ``[K | 0]``.
    """
    kk = _floats(k, "k", 9)
    pp = (
        _floats(p, "p", 12)
        if p is not None
        else np.array(
            [kk[0], kk[1], kk[2], 0.0, kk[3], kk[4], kk[5], 0.0, kk[6], kk[7], kk[8], 0.0]
        )
    )
    return new(
        "sensor_msgs/msg/CameraInfo",
        header=_header(stamp, frame_id),
        height=int(height),
        width=int(width),
        distortion_model=str(distortion_model),
        d=_floats(d, "d"),
        k=kk,
        r=_floats(r, "r", 9),
        p=pp,
    )


def line_strip_marker(
    new: Factory,
    stamp: Stamp,
    points_xy_m: ArrayLike,
    *,
    ns: str = "amscr",
    marker_id: int = 0,
    width_m: float = 0.001,
    rgba: Sequence[float] = (0.1, 0.6, 1.0, 1.0),
    frame_id: str = "rig",
    out: Any = None,
) -> Any:
    """``visualization_msgs/msg/Marker`` LINE_STRIP through points (x, y, 0) in m.

    Parameters
    ----------
    points_xy_m : array-like, shape (k, 2)
        The points, m, in the plane z = 0.
    width_m : float
        Line width (``scale.x``), m.
    rgba : 4 floats
        Colour, each 0..1. The marker never expires (``lifetime`` 0); publishing it again
        with the same ``ns`` and ``marker_id`` replaces it.
    out : Marker, optional
        A marker made by this builder with as many points: updated in place (stamp,
        colour, coordinates) and returned; about 10x cheaper than a new message, for a
        publisher at a high rate (rclpy serializes at ``publish``, so the object may be
        reused at once).
    """
    pts = np.asarray(points_xy_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise BagInputError(f"points_xy_m must be a (k, 2) array of metres, got shape {pts.shape}")
    r, g, b, a = (float(c) for c in rgba)
    if out is not None and len(out.points) == pts.shape[0]:
        out.header.stamp = time(new, int(stamp)) if isinstance(stamp, (int, np.integer)) else stamp
        out.color.r, out.color.g, out.color.b, out.color.a = r, g, b, a
        for point, (x, y) in zip(out.points, pts.tolist(), strict=True):
            point.x, point.y = x, y
        return out
    return new(
        "visualization_msgs/msg/Marker",
        header=_header(stamp, frame_id),
        ns=str(ns),
        id=int(marker_id),
        type=MARKER_LINE_STRIP,
        action=MARKER_ADD,
        pose={"orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        scale={"x": float(width_m), "y": 0.0, "z": 0.0},
        color={"r": r, "g": g, "b": b, "a": a},
        points=[{"x": x, "y": y, "z": 0.0} for x, y in pts.tolist()],
    )


def diagnostic_array(new: Factory, stamp: Stamp, statuses: Iterable[Mapping[str, Any]]) -> Any:
    """``diagnostic_msgs/msg/DiagnosticArray``.

    Parameters
    ----------
    statuses : iterable of mappings
        Each with ``name`` and optionally ``level`` (0 OK, 1 WARN, 2 ERROR, 3 STALE),
        ``message``, ``hardware_id`` and ``values`` (a mapping of str to str).
    """
    items = []
    for status in statuses:
        values = [
            {"key": str(k), "value": str(v)} for k, v in dict(status.get("values", {})).items()
        ]
        items.append(
            {
                "level": int(status.get("level", 0)),
                "name": str(status["name"]),
                "message": str(status.get("message", "")),
                "hardware_id": str(status.get("hardware_id", "")),
                "values": values,
            }
        )
    return new("diagnostic_msgs/msg/DiagnosticArray", header=_header(stamp, ""), status=items)


# --------------------------------------------------------------------------- readers

IMAGE_CHANNELS: Mapping[str, int] = {
    "mono8": 1,
    "8UC1": 1,
    "bgr8": 3,
    "rgb8": 3,
    "8UC3": 3,
    "bgra8": 4,
    "rgba8": 4,
    "8UC4": 4,
}
"""8-bit encodings :func:`image_array` reads, with their channel counts (image_encodings)."""


def image_array(msg: Any) -> tuple[NDArray[np.uint8] | None, str]:
    """The pixels of a sensor_msgs/Image as (H, W) or (H, W, C) uint8 (BGR order), or None and why.

    Reads 8-bit mono, BGR(A) and RGB(A) (RGB is reordered to BGR, as OpenCV expects);
    any other encoding, an empty frame or a buffer shorter than ``step * height`` gives
    None and a one-line reason. Never raises for a bad message.
    """
    enc = str(msg.encoding)
    channels = IMAGE_CHANNELS.get(enc)
    if channels is None:
        return None, f"unsupported image encoding {enc!r}; supported: {', '.join(IMAGE_CHANNELS)}"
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


def posture_shape(msg: Any) -> NDArray[np.float64]:
    """(k, 2) centreline points (m) of a Posture."""
    return np.column_stack(
        [np.asarray(msg.shape_x_m, dtype=np.float64), np.asarray(msg.shape_y_m, dtype=np.float64)]
    )
