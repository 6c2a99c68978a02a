"""Messages <-> arrays: the one place where amscr_msgs fields meet the core's numbers.

Angles in rad, fields in A/m, currents in A, positions in m (Posture) or mm
(TipMeasurement), as the .msg files say.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from numpy.typing import NDArray

from amscr_msgs.msg import CoilCurrents, FieldRequest, FieldState, Posture, TipMeasurement

Array = NDArray[np.float64]


def stamp_from_ns(t_ns: int) -> Time:
    """builtin_interfaces/Time from nanoseconds."""
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def ns_from_stamp(stamp: Time) -> int:
    """Nanoseconds from builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def field_request(magnitude_a_per_m: float, direction_rad: float, stamp: Time, frame_id: str = "rig") -> FieldRequest:
    msg = FieldRequest()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.magnitude_a_per_m = float(magnitude_a_per_m)
    msg.direction_rad = float(direction_rad)
    return msg


def field_state(field_a_per_m: Array, magnitude: float, direction_rad: float, stamp: Time,
                frame_id: str = "rig") -> FieldState:
    msg = FieldState()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.field_a_per_m.x, msg.field_a_per_m.y, msg.field_a_per_m.z = (float(v) for v in field_a_per_m)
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
    return np.column_stack([np.asarray(msg.shape_x_m, dtype=np.float64), np.asarray(msg.shape_y_m, dtype=np.float64)])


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
