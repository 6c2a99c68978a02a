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

Messages are the typestore's dataclasses. Their constructors want every field, so
:func:`make_message` fills the fields not given with zeros, empty strings and empty
arrays (numeric arrays are numpy arrays, as rosbags expects). The ``make_*`` helpers are
the message builders of :mod:`amscr_ros.bags.builders` (the one family the nodes use
too, through :mod:`amscr_ros.nodes.convert`) bound to it: plain Python values in (SI
units, rad, A/m, ns), typestore messages out.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.bags import builders as B
from amscr_ros.bags.errors import BagInputError, BagTypeError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

MSG_PACKAGE = B.MSG_PACKAGE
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
    if kind == Nodetype.NAME and isinstance(value, Mapping):
        return make_message(arg, typestore=store, **value)  # a nested message's fields
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        sub, count = arg
        if sub[0] == Nodetype.BASE and sub[1][0] in _NUMPY_DTYPES:
            array = np.ascontiguousarray(value, dtype=_NUMPY_DTYPES[sub[1][0]]).reshape(-1)
            if kind == Nodetype.ARRAY and array.size != count:
                raise BagInputError(f"{where}: expected {count} values, got {array.size}")
            return array
        return [_coerce(store, sub, item, where) for item in value]
    return value


def make_message(msgtype: str, *, typestore: Typestore | None = None, **fields: Any) -> Any:
    """Build a message of any known type; fields not given are zero / empty.

    Parameters
    ----------
    msgtype : str
        Type name, ``pkg/msg/Name``.
    **fields
        Field values. Numeric arrays may be any array-like (converted to numpy with the
        field's dtype; fixed-size arrays must have the right length); a nested message
        may be given as a dict of its fields.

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


def rosbags_message(msgtype: str, /, **fields: Any) -> Any:
    """The builders' factory for rosbags: :func:`make_message` with the process typestore."""
    return make_message(msgtype, **fields)


def make_time(t_ns: int) -> Any:
    """``builtin_interfaces/msg/Time`` for a time in ns (>= 0)."""
    return B.time(rosbags_message, t_ns)


def make_header(t_ns: int, frame_id: str = "") -> Any:
    """``std_msgs/msg/Header`` with the stamp ``t_ns`` (ns) and a frame id."""
    return B.header(rosbags_message, t_ns, frame_id)


stamp_ns = B.stamp_ns


def make_field_request(
    t_ns: int, magnitude: float, direction: float, *, frame_id: str = ""
) -> Any:
    """``amscr_msgs/msg/FieldRequest``: |H| in A/m and direction phi in rad."""
    return B.field_request(rosbags_message, t_ns, magnitude, direction, frame_id=frame_id)


def make_field_state(t_ns: int, magnitude: float, direction: float, *, frame_id: str = "") -> Any:
    """``amscr_msgs/msg/FieldState`` of the in-plane field H = |H| (-sin phi, cos phi, 0)."""
    return B.field_state(rosbags_message, t_ns, magnitude, direction, frame_id=frame_id)


def make_coil_currents(t_ns: int, **fields: Any) -> Any:
    """``amscr_msgs/msg/CoilCurrents`` (see :func:`amscr_ros.bags.builders.coil_currents`)."""
    return B.coil_currents(rosbags_message, t_ns, **fields)


def make_posture(t_ns: int, segment_angles: ArrayLike, **fields: Any) -> Any:
    """``amscr_msgs/msg/Posture`` (see :func:`amscr_ros.bags.builders.posture`)."""
    return B.posture(rosbags_message, t_ns, segment_angles, **fields)


def make_tip_measurement(t_ns: int, tip_angle: float, **fields: Any) -> Any:
    """``amscr_msgs/msg/TipMeasurement`` (see :func:`amscr_ros.bags.builders.tip_measurement`)."""
    return B.tip_measurement(rosbags_message, t_ns, tip_angle, **fields)


def make_experiment_event(
    t_ns: int, kind: int, experiment: str, phase: str = "", **fields: Any
) -> Any:
    """``amscr_msgs/msg/ExperimentEvent``; ``kind`` is one of its KIND_* constants."""
    return B.experiment_event(rosbags_message, t_ns, kind, experiment, phase, **fields)


def make_image(t_ns: int, pixels: ArrayLike, *, frame_id: str = "camera") -> Any:
    """``sensor_msgs/msg/Image`` (mono8) from a 2-D uint8 array of shape (height, width)."""
    return B.image_mono8(rosbags_message, t_ns, pixels, frame_id=frame_id)


def image_pixels(msg: Any) -> NDArray[np.uint8]:
    """The pixels of a mono8 ``sensor_msgs/msg/Image`` as an array of shape (height, width).

    Raises
    ------
    BagInputError
        Another encoding, or a malformed image (the reason of
        :func:`amscr_ros.bags.builders.image_array`).
    """
    if msg.encoding != "mono8":
        raise BagInputError(f"image encoding {msg.encoding!r} is not supported (mono8 only)")
    pixels, why = B.image_array(msg)
    if pixels is None:
        raise BagInputError(why)
    return pixels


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
    return B.camera_info(
        rosbags_message,
        t_ns,
        width=width,
        height=height,
        k=B.pinhole_k(fx, fy, cx, cy),
        d=distortion,
        distortion_model=distortion_model if len(distortion) else "",
        frame_id=frame_id,
    )


def make_line_strip_marker(t_ns: int, x_m: ArrayLike, y_m: ArrayLike, **fields: Any) -> Any:
    """``visualization_msgs/msg/Marker`` LINE_STRIP through points (x, y, 0) in m."""
    xs = np.asarray(x_m, dtype=np.float64).reshape(-1)
    ys = np.asarray(y_m, dtype=np.float64).reshape(-1)
    if xs.shape != ys.shape:
        raise BagInputError(f"x_m and y_m must have the same length, got {xs.size} and {ys.size}")
    return B.line_strip_marker(rosbags_message, t_ns, np.column_stack([xs, ys]), **fields)


def make_diagnostic_array(t_ns: int, statuses: Iterable[Mapping[str, Any]]) -> Any:
    """``diagnostic_msgs/msg/DiagnosticArray`` (see :mod:`amscr_ros.bags.builders`)."""
    return B.diagnostic_array(rosbags_message, t_ns, statuses)
