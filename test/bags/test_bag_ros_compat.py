"""Our offline types against the real ROS build of amscr_msgs (needs rclpy; marker ``ros``).

- the RIHS01 type hashes rosbags computes (written to metadata.yaml and checked by readers)
  equal those of rosidl (``share/amscr_msgs/msg/<Name>.json``);
- CDR bytes from rclpy deserialize with our typestore and serialize back to our bytes, and
  ours deserialize in rclpy. (The raw bytes differ in alignment padding, which rclpy
  leaves uninitialized, and ``serialize_message`` may append a few bytes, so they are
  compared after a round trip.)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from amscr_ros.bags import types as M

pytestmark = pytest.mark.ros

NAMES = (
    "FieldRequest",
    "FieldState",
    "CoilCurrents",
    "Posture",
    "TipMeasurement",
    "ExperimentEvent",
)


def rosidl_hash(name: str) -> str:
    import os

    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        path = Path(prefix) / "share" / "amscr_msgs" / "msg" / f"{name}.json"
        if path.is_file():
            return json.loads(path.read_text())["type_hashes"][0]["hash_string"]
    pytest.skip("the amscr_msgs type description files are not installed")


def test_type_hashes_match_rosidl() -> None:
    pytest.importorskip("amscr_msgs.msg")
    store = M.get_typestore()
    for name in NAMES:
        assert store.hash_rihs01(f"amscr_msgs/msg/{name}") == rosidl_hash(name), name


def test_cdr_matches_rclpy() -> None:
    A = pytest.importorskip("amscr_msgs.msg")
    from rclpy.serialization import deserialize_message, serialize_message

    t = 1_700_000_000_123_456_789
    ros = A.Posture()
    ros.header.stamp.sec, ros.header.stamp.nanosec = divmod(t, 10**9)
    ros.header.frame_id = "rig"
    ros.segment_angles_rad = [0.1, 0.2]
    ros.tip_angle_rad = 0.2
    ros.branch = 3
    ros.stable = True
    ros.field_magnitude_a_per_m = 3e4
    ros.snapped = True
    ours = M.make_posture(
        t, [0.1, 0.2], branch=3, stable=True, field_magnitude=3e4, snapped=True, frame_id="rig"
    )
    coil = A.CoilCurrents()
    coil.state = 1
    coil.measured_a = [1.0, 2.0, 3.0]
    coil.saturation_scale = 1.0
    coil.fault = "hot"
    our_coil = M.make_coil_currents(0, measured=[1.0, 2.0, 3.0], fault="hot")
    for ros_msg, our_msg in ((ros, ours), (coil, our_coil)):
        name = M.msgtype_of(our_msg)
        raw = serialize_message(ros_msg)  # may carry up to 8 trailing bytes: tolerated
        assert M.serialize(M.deserialize(raw, name)) == M.serialize(our_msg)
        back = deserialize_message(M.serialize(our_msg), type(ros_msg))
        assert M.serialize(M.deserialize(serialize_message(back), name)) == M.serialize(our_msg)
    back = deserialize_message(M.serialize(ours), A.Posture)
    assert back.snapped and np.allclose(back.segment_angles_rad, [0.1, 0.2])
    assert back.header.stamp.nanosec == 123_456_789


def test_one_builder_family_two_bindings() -> None:
    """Each builder gives the same message through rosbags and through rclpy.

    (The nodes publish what nodes/convert.py builds with the rclpy factory; the offline
    tools write what bags/types.py builds with the rosbags factory; both are the builders
    of bags/builders.py.)
    """
    pytest.importorskip("amscr_msgs.msg")
    from rclpy.serialization import serialize_message

    from amscr_ros.bags import builders as B
    from amscr_ros.nodes import convert

    t = 1_700_000_000_123_456_789
    shape = np.column_stack([np.zeros(4), np.linspace(0.0, 0.025, 4)])
    cases = [
        lambda new: B.field_request(new, t, 3e4, -1.25, frame_id="rig"),
        lambda new: B.field_state(new, t, 3e4, 0.5, field_a_per_m=[1.0, 2.0, 3.0]),
        lambda new: B.coil_currents(new, t, measured=[1.0, -2.0, 3.0], saturated=True, fault="x"),
        lambda new: B.posture(new, t, [0.1, 0.2], shape_x=shape[:, 0], shape_y=shape[:, 1]),
        lambda new: B.tip_measurement(new, t, float("nan"), valid=False, reason="glare"),
        lambda new: B.experiment_event(new, t, 1, "sweep", "up", step_index=3, detail="d"),
        lambda new: B.image_mono8(new, t, np.arange(48 * 64, dtype=np.uint8).reshape(48, 64)),
        lambda new: B.camera_info(
            new, t, width=64, height=48, k=B.pinhole_k(10.0, 11.0, 32.0, 24.0), d=[0.1] * 5
        ),
        lambda new: B.line_strip_marker(new, t, shape, ns="p", rgba=(1.0, 0.0, 0.0, 0.5)),
        lambda new: B.diagnostic_array(
            new, t, [{"name": "a", "level": 2, "message": "m", "values": {"k": "v"}}]
        ),
    ]
    for case in cases:
        ours = case(M.rosbags_message)
        ros = case(convert.rclpy_message)
        name = M.msgtype_of(ours)
        assert M.serialize(M.deserialize(serialize_message(ros), name)) == M.serialize(ours), name
    assert (
        B.MARKER_LINE_STRIP == M.get_typestore().types["visualization_msgs/msg/Marker"].LINE_STRIP
    )
    assert B.MARKER_ADD == M.get_typestore().types["visualization_msgs/msg/Marker"].ADD
