"""Message types for the bag tools, with no ROS installation needed.

A rosbags typestore holds the standard ROS 2 Jazzy types (``Stores.ROS2_JAZZY``) plus the
amscr_msgs types, registered at run time from the ``.msg`` files of the interface
package. The files are looked for, in this order:

1. the folder named by the environment variable ``AMSCR_MSG_DIR`` (if set, it must hold
   ``*.msg`` files);
2. the source checkout: ``<repo>/msg_defs/amscr_msgs/msg`` next to this package;
3. an install: ``<prefix>/share/amscr_msgs/msg`` (what colcon installs) or
   ``<prefix>/share/amscr_ros/msg_defs/amscr_msgs/msg``, for every prefix in
   ``AMENT_PREFIX_PATH`` and then ``sys.prefix``.

The typestore is built once per process (:func:`get_typestore`, thread-safe) and must not
be modified; :func:`new_typestore` gives a private one.

Messages are the typestore's dataclasses. Their constructors want every field, so the
``make_*`` helpers build them from plain Python values (SI units, rad, A/m, ns), filling
the fields not given with zeros, empty strings and empty arrays (:func:`make_message`).
Numeric arrays are numpy arrays, as rosbags expects.
"""

from __future__ import annotations

import math
import os
import sys
import threading
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.bags.errors import BagInputError, BagTypeError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

MSG_PACKAGE = "amscr_msgs"
"""ROS package of our message types (``amscr_msgs/msg/<Name>``)."""

MSG_DIR_ENV = "AMSCR_MSG_DIR"
"""Environment variable that overrides where the ``.msg`` files are found."""

_NUMPY_DTYPES: Mapping[str, type[np.generic]] = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}

_LOCK = threading.Lock()
_CACHE: dict[str, Any] = {}


# --------------------------------------------------------------------------- lookup


def _candidate_msg_dirs() -> list[Path]:
    """Folders that may hold the amscr_msgs ``.msg`` files, in search order."""
    here = Path(__file__).resolve()
    candidates = [here.parents[2] / "msg_defs" / MSG_PACKAGE / "msg"]
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        share = Path(prefix) / "share"
        candidates.append(share / MSG_PACKAGE / "msg")
        candidates.append(share / "amscr_ros" / "msg_defs" / MSG_PACKAGE / "msg")
    return candidates


def find_msg_dir() -> Path:
    """Return the folder holding the amscr_msgs ``.msg`` files (see the module docstring).

    Raises
    ------
    BagTypeError
        ``AMSCR_MSG_DIR`` is set but holds no ``.msg`` file, or no candidate folder has any;
        the message lists the folders searched.
    """
    override = os.environ.get(MSG_DIR_ENV)
    if override:
        path = Path(override)
        if not any(path.glob("*.msg")):
            raise BagTypeError(f"{MSG_DIR_ENV}={override!r} holds no .msg file")
        return path
    candidates = _candidate_msg_dirs()
    for path in candidates:
        if any(path.glob("*.msg")):
            return path
    searched = ", ".join(str(p) for p in candidates)
    raise BagTypeError(
        f"cannot find the {MSG_PACKAGE} .msg files; searched: {searched} "
        f"(set {MSG_DIR_ENV} to the folder holding them)"
    )


def load_msg_types(msg_dir: Path | str) -> dict[str, Any]:
    """Parse every ``*.msg`` file of a folder into rosbags type definitions.

    Parameters
    ----------
    msg_dir : path
        Folder with ``Name.msg`` files; each becomes ``amscr_msgs/msg/Name``.

    Returns
    -------
    dict
        rosbags ``Typesdict`` (type name -> (constants, fields)), ready for
        ``Typestore.register``.

    Raises
    ------
    BagTypeError
        A file cannot be read or parsed; the message names it.
    """
    from rosbags.typesys import TypesysError, get_types_from_msg

    typs: dict[str, Any] = {}
    for path in sorted(Path(msg_dir).glob("*.msg")):
        name = f"{MSG_PACKAGE}/msg/{path.stem}"
        try:
            typs.update(get_types_from_msg(path.read_text(encoding="utf-8"), name))
        except (OSError, UnicodeDecodeError, TypesysError) as err:
            reason = " ".join(str(err).split())  # rosbags' parse errors span several lines
            raise BagTypeError(f"cannot load message definition {path}: {reason}") from err
    return typs


def _check_references(store: Typestore, names: Iterable[str], folder: Path) -> None:
    """Every nested type used by ``names`` must be known (rosbags parses typos as types)."""
    from rosbags.interfaces import Nodetype

    for name in names:
        for fieldname, desc in store.fielddefs[name][1]:
            kind, arg = desc
            nested = (
                arg
                if kind == Nodetype.NAME
                else (
                    arg[0][1]
                    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE) and arg[0][0] == Nodetype.NAME
                    else None
                )
            )
            if nested is not None and nested not in store.fielddefs:
                raise BagTypeError(
                    f"{folder / (name.rsplit('/', 1)[-1] + '.msg')}: field {fieldname!r} has "
                    f"unknown type {nested!r}"
                )


def new_typestore(msg_dir: Path | str | None = None) -> Typestore:
    """Build a fresh Jazzy typestore with the amscr_msgs types registered.

    Parameters
    ----------
    msg_dir : path, optional
        Folder of the ``.msg`` files; default :func:`find_msg_dir`.
    """
    from rosbags.typesys import Stores, TypesysError
    from rosbags.typesys import get_typestore as rosbags_typestore

    store = rosbags_typestore(Stores.ROS2_JAZZY)
    folder = Path(msg_dir) if msg_dir is not None else find_msg_dir()
    typs = load_msg_types(folder)
    try:
        store.register(typs)
    except TypesysError as err:
        raise BagTypeError(f"cannot register the message types of {folder}: {err}") from err
    _check_references(store, typs, folder)
    return store


def get_typestore() -> Typestore:
    """The process-wide typestore: ROS 2 Jazzy types plus amscr_msgs (built once, cached).

    Do not register further types into it; use :func:`new_typestore` for that.
    """
    store = _CACHE.get("store")
    if store is None:
        with _LOCK:
            store = _CACHE.get("store")
            if store is None:
                store = _CACHE["store"] = new_typestore()
    return store


# --------------------------------------------------------------------------- serde


def msgtype_of(msg: object) -> str:
    """Return the type name (``pkg/msg/Name``) of a typestore message object.

    Raises
    ------
    BagTypeError
        ``msg`` is not a typestore message (it has no ``__msgtype__``).
    """
    name = getattr(msg, "__msgtype__", None)
    if not isinstance(name, str):
        raise BagTypeError(
            f"{type(msg).__name__} object is not a rosbags message "
            "(no __msgtype__); build it with amscr_ros.bags.types"
        )
    return name


def serialize(
    msg: object, msgtype: str | None = None, *, typestore: Typestore | None = None
) -> bytes:
    """Serialize a message to CDR (little endian, with the 4-byte encapsulation header).

    The result is what an rclpy subscription with ``raw=True`` delivers.

    Parameters
    ----------
    msg : message object
    msgtype : str, optional
        Type name; default the message's own ``__msgtype__``.
    typestore : optional
        Default :func:`get_typestore`.
    """
    store = typestore if typestore is not None else get_typestore()
    name = msgtype if msgtype is not None else msgtype_of(msg)
    _check_known(store, name)
    try:
        return bytes(store.serialize_cdr(msg, name, little_endian=True))
    except Exception as err:  # rosbags raises struct/attribute/type errors on bad fields
        raise BagTypeError(
            f"cannot serialize {name} message: {type(err).__name__}: {err}"
        ) from err


def deserialize(
    data: bytes | bytearray | memoryview, msgtype: str, *, typestore: Typestore | None = None
) -> Any:
    """Deserialize CDR bytes (with the encapsulation header) into a message object.

    Raises
    ------
    BagTypeError
        Unknown type, or the bytes are not a valid CDR message of that type.
    """
    store = typestore if typestore is not None else get_typestore()
    _check_known(store, msgtype)
    try:
        return deserialize_cdr(store, data, msgtype)
    except Exception as err:  # SerdeError, struct.error, ValueError, IndexError
        raise BagTypeError(f"cannot deserialize {len(data)} bytes as {msgtype}: {err}") from err


MAX_TRAILING_BYTES = 16
"""Bytes after the end of a CDR message that :func:`deserialize_cdr` tolerates."""


def deserialize_cdr(store: Typestore, data: bytes | bytearray | memoryview, msgtype: str) -> Any:
    """``store.deserialize_cdr`` that tolerates a few trailing bytes after the message.

    rosbags rejects more than 3 bytes after the message ("CDR message size mismatch").
    ``rclpy.serialization.serialize_message`` on Jazzy can return a buffer 8 bytes longer
    than the message (seen with amscr_msgs/Posture; what a raw subscription receives over
    DDS is exact), so up to :data:`MAX_TRAILING_BYTES` are accepted here. Raises rosbags'
    ``SerdeError`` (or struct/value errors) otherwise.
    """
    from rosbags.serde import SerdeError

    try:
        # rosbags reads any buffer; its annotation names only bytes and memoryview
        return store.deserialize_cdr(data, msgtype)  # type: ignore[arg-type]
    except SerdeError as err:
        if "size mismatch" not in str(err):
            raise
        view = memoryview(data)
        msgdef = store.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if view[1] else msgdef.deserialize_cdr_be
        message, pos = func(view[4:], 0, msgdef.cls, store)
        if len(view) - 4 - pos > MAX_TRAILING_BYTES:
            raise
        return message


def _check_known(store: Typestore, msgtype: str) -> None:
    if msgtype not in store.fielddefs:
        raise BagTypeError(
            f"unknown message type {msgtype!r} (expected pkg/msg/Name of a "
            "Jazzy or amscr_msgs type)"
        )


# --------------------------------------------------------------------------- builders


def _default_value(store: Typestore, desc: tuple[Any, Any]) -> Any:
    """Zero value of one field description of the rosbags parse tree."""
    from rosbags.interfaces import Nodetype

    kind, arg = desc
    if kind == Nodetype.BASE:
        base = arg[0]
        if base in ("string", "wstring"):
            return ""
        if base == "bool":
            return False
        if base in ("float32", "float64", "float128"):
            return 0.0
        return 0
    if kind == Nodetype.NAME:
        return make_message(arg, typestore=store)
    sub, count = arg
    sub_kind, sub_arg = sub
    if sub_kind == Nodetype.BASE and sub_arg[0] in _NUMPY_DTYPES:
        length = count if kind == Nodetype.ARRAY else 0
        return np.zeros(length, dtype=_NUMPY_DTYPES[sub_arg[0]])
    if kind == Nodetype.ARRAY:
        return [_default_value(store, sub) for _ in range(count)]
    return []


def _coerce(store: Typestore, desc: tuple[Any, Any], value: Any, where: str) -> Any:
    """Convert a plain value to what rosbags expects for a field (numpy for numbers)."""
    from rosbags.interfaces import Nodetype

    kind, arg = desc
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        sub, count = arg
        if sub[0] == Nodetype.BASE and sub[1][0] in _NUMPY_DTYPES:
            array = np.asarray(value, dtype=_NUMPY_DTYPES[sub[1][0]]).reshape(-1)
            if kind == Nodetype.ARRAY and array.size != count:
                raise BagInputError(f"{where}: expected {count} values, got {array.size}")
            return array
        return list(value)
    return value


def make_message(msgtype: str, *, typestore: Typestore | None = None, **fields: Any) -> Any:
    """Build a message of any known type; fields not given are zero / empty.

    Parameters
    ----------
    msgtype : str
        Type name, ``pkg/msg/Name``.
    **fields
        Field values. Numeric arrays may be any array-like (converted to numpy with the
        field's dtype; fixed-size arrays must have the right length).

    Raises
    ------
    BagTypeError
        Unknown type.
    BagInputError
        A field name is not a field of the type, or an array has the wrong length.
    """
    store = typestore if typestore is not None else get_typestore()
    _check_known(store, msgtype)
    _, fielddefs = store.fielddefs[msgtype]
    names = [name for name, _ in fielddefs]
    unknown = sorted(set(fields) - set(names))
    if unknown:
        raise BagInputError(f"{msgtype} has no field(s) {unknown}; its fields are {names}")
    values = {}
    for name, desc in fielddefs:
        if name in fields:
            values[name] = _coerce(store, desc, fields[name], f"{msgtype}.{name}")
        else:
            values[name] = _default_value(store, desc)
    return store.types[msgtype](**values)


def _check_ns(t_ns: int, name: str = "t_ns") -> int:
    if isinstance(t_ns, bool) or not isinstance(t_ns, (int, np.integer)):
        raise BagInputError(f"{name} must be an integer number of ns, got {t_ns!r}")
    value = int(t_ns)
    if not 0 <= value < 2**63:
        raise BagInputError(f"{name} must be in [0, 2**63) ns, got {value}")
    return value


def _check_finite(value: float, name: str, *, minimum: float | None = None) -> float:
    number = float(value)
    if not math.isfinite(number) or (minimum is not None and number < minimum):
        allowed = "finite" if minimum is None else f"finite and >= {minimum}"
        raise BagInputError(f"{name} must be {allowed}, got {value!r}")
    return number


def make_time(t_ns: int) -> Any:
    """``builtin_interfaces/msg/Time`` for a time in ns (>= 0)."""
    value = _check_ns(t_ns)
    sec, nanosec = divmod(value, 1_000_000_000)
    if sec >= 2**31:
        raise BagInputError(f"t_ns={value} does not fit builtin_interfaces/Time (int32 seconds)")
    return make_message("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)


def make_header(t_ns: int, frame_id: str = "") -> Any:
    """``std_msgs/msg/Header`` with the stamp ``t_ns`` (ns) and a frame id."""
    return make_message("std_msgs/msg/Header", stamp=make_time(t_ns), frame_id=frame_id)


def stamp_ns(header_or_msg: Any) -> int:
    """Stamp of a Header (or of a message with a ``header`` field) in ns."""
    header = getattr(header_or_msg, "header", header_or_msg)
    stamp = header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def make_field_request(
    t_ns: int, magnitude: float, direction: float, *, frame_id: str = ""
) -> Any:
    """``amscr_msgs/msg/FieldRequest``: |H| in A/m (>= 0) and direction phi in rad."""
    return make_message(
        f"{MSG_PACKAGE}/msg/FieldRequest",
        header=make_header(t_ns, frame_id),
        magnitude_a_per_m=_check_finite(magnitude, "magnitude", minimum=0.0),
        direction_rad=_check_finite(direction, "direction"),
    )


def make_field_state(t_ns: int, magnitude: float, direction: float, *, frame_id: str = "") -> Any:
    """``amscr_msgs/msg/FieldState`` of the in-plane field H = |H| (-sin phi, cos phi, 0)."""
    mag = _check_finite(magnitude, "magnitude", minimum=0.0)
    phi = _check_finite(direction, "direction")
    vector = make_message(
        "geometry_msgs/msg/Vector3", x=-mag * math.sin(phi), y=mag * math.cos(phi), z=0.0
    )
    return make_message(
        f"{MSG_PACKAGE}/msg/FieldState",
        header=make_header(t_ns, frame_id),
        field_a_per_m=vector,
        magnitude_a_per_m=mag,
        direction_rad=phi,
    )


def make_coil_currents(
    t_ns: int,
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
    return make_message(
        f"{MSG_PACKAGE}/msg/CoilCurrents",
        header=make_header(t_ns, frame_id),
        state=state,
        requested_a=requested,
        commanded_a=commanded,
        measured_a=measured,
        saturated=bool(saturated),
        saturation_scale=float(saturation_scale),
        watchdog_tripped=bool(watchdog_tripped),
        fault=fault,
    )


def make_posture(
    t_ns: int,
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
    """
    angles = np.asarray(segment_angles, dtype=np.float64).reshape(-1)
    if tip_angle is None:
        tip_angle = float(angles[-1]) if angles.size else 0.0
    return make_message(
        f"{MSG_PACKAGE}/msg/Posture",
        header=make_header(t_ns, frame_id),
        segment_angles_rad=angles,
        tip_angle_rad=float(tip_angle),
        shape_x_m=shape_x,
        shape_y_m=shape_y,
        branch=int(branch),
        stable=bool(stable),
        stability_margin=float(stability_margin),
        field_magnitude_a_per_m=float(field_magnitude),
        field_direction_rad=float(field_direction),
        snapped=bool(snapped),
    )


def make_tip_measurement(
    t_ns: int,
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
    return make_message(
        f"{MSG_PACKAGE}/msg/TipMeasurement",
        header=make_header(t_ns, frame_id),
        valid=bool(valid),
        reason=reason,
        tip_angle_rad=float(tip_angle),
        tip_x_mm=float(tip_x_mm),
        tip_y_mm=float(tip_y_mm),
        confidence=float(confidence),
    )


def make_experiment_event(
    t_ns: int,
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
    return make_message(
        f"{MSG_PACKAGE}/msg/ExperimentEvent",
        header=make_header(t_ns, frame_id),
        kind=int(kind),
        experiment=experiment,
        phase=phase,
        step_index=int(step_index),
        repeat_index=int(repeat_index),
        target_magnitude_a_per_m=float(target_magnitude),
        target_direction_rad=float(target_direction),
        detail=detail,
    )


def make_image(t_ns: int, pixels: ArrayLike, *, frame_id: str = "camera") -> Any:
    """``sensor_msgs/msg/Image`` (mono8) from a 2-D uint8 array of shape (height, width)."""
    image = np.asarray(pixels)
    if image.ndim != 2 or image.dtype != np.uint8:
        raise BagInputError(
            f"pixels must be a 2-D uint8 array (mono8), got shape {image.shape} "
            f"dtype {image.dtype}"
        )
    height, width = image.shape
    return make_message(
        "sensor_msgs/msg/Image",
        header=make_header(t_ns, frame_id),
        height=height,
        width=width,
        encoding="mono8",
        is_bigendian=0,
        step=width,
        data=np.ascontiguousarray(image).reshape(-1),
    )


def image_pixels(msg: Any) -> NDArray[np.uint8]:
    """The pixels of a mono8 ``sensor_msgs/msg/Image`` as an array of shape (height, width)."""
    if msg.encoding != "mono8":
        raise BagInputError(f"image encoding {msg.encoding!r} is not supported (mono8 only)")
    rows = np.asarray(msg.data, dtype=np.uint8).reshape(msg.height, msg.step)
    return rows[:, : msg.width]


def make_camera_info(
    t_ns: int,
    width: int,
    height: int,
    *,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    distortion: Sequence[float] = (),
    distortion_model: str = "plumb_bob",
    frame_id: str = "camera",
) -> Any:
    """``sensor_msgs/msg/CameraInfo`` of a pinhole camera (pixels), identity rectification."""
    k = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
    p = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return make_message(
        "sensor_msgs/msg/CameraInfo",
        header=make_header(t_ns, frame_id),
        height=int(height),
        width=int(width),
        distortion_model=distortion_model if distortion else "",
        d=list(distortion),
        k=k,
        r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p=p,
    )


def make_line_strip_marker(
    t_ns: int,
    x_m: ArrayLike,
    y_m: ArrayLike,
    *,
    ns: str = "amscr",
    marker_id: int = 0,
    width_m: float = 0.001,
    rgba: Sequence[float] = (0.1, 0.6, 1.0, 1.0),
    frame_id: str = "rig",
) -> Any:
    """``visualization_msgs/msg/Marker`` LINE_STRIP through points (x, y, 0) in m."""
    xs = np.asarray(x_m, dtype=np.float64).reshape(-1)
    ys = np.asarray(y_m, dtype=np.float64).reshape(-1)
    if xs.shape != ys.shape:
        raise BagInputError(f"x_m and y_m must have the same length, got {xs.size} and {ys.size}")
    points = [
        make_message("geometry_msgs/msg/Point", x=float(x), y=float(y), z=0.0)
        for x, y in zip(xs, ys, strict=True)
    ]
    r, g, b, a = (float(c) for c in rgba)
    store = get_typestore()
    # the generated class: its constants are not in rosbags' MsgType annotation
    marker_cls: Any = store.types["visualization_msgs/msg/Marker"]
    pose = make_message(
        "geometry_msgs/msg/Pose", orientation=make_message("geometry_msgs/msg/Quaternion", w=1.0)
    )
    return make_message(
        "visualization_msgs/msg/Marker",
        header=make_header(t_ns, frame_id),
        ns=ns,
        id=int(marker_id),
        type=marker_cls.LINE_STRIP,
        action=marker_cls.ADD,
        pose=pose,
        scale=make_message("geometry_msgs/msg/Vector3", x=float(width_m)),
        color=make_message("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=a),
        points=points,
    )


def make_diagnostic_array(t_ns: int, statuses: Iterable[Mapping[str, Any]]) -> Any:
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
            make_message("diagnostic_msgs/msg/KeyValue", key=str(k), value=str(v))
            for k, v in dict(status.get("values", {})).items()
        ]
        items.append(
            make_message(
                "diagnostic_msgs/msg/DiagnosticStatus",
                level=int(status.get("level", 0)),
                name=str(status["name"]),
                message=str(status.get("message", "")),
                hardware_id=str(status.get("hardware_id", "")),
                values=values,
            )
        )
    return make_message(
        "diagnostic_msgs/msg/DiagnosticArray", header=make_header(t_ns), status=items
    )
