"""The typestore, message builders and CDR helpers; the bag tools import no ROS."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amscr_ros.bags import topics as T
from amscr_ros.bags import types as M
from amscr_ros.bags.errors import BagTypeError

REPO = Path(__file__).resolve().parents[2]


def test_typestore_has_jazzy_and_our_types() -> None:
    store = M.get_typestore()
    assert store is M.get_typestore()  # cached
    for spec in T.DEFAULT_TOPICS:
        assert spec.msgtype in store.fielddefs, spec.msgtype
    coil = store.types["amscr_msgs/msg/CoilCurrents"]
    assert (coil.STATE_DISABLED, coil.STATE_ENABLED, coil.STATE_ESTOP) == (0, 1, 2)


def test_msg_dir_lookup(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv(M.MSG_DIR_ENV, raising=False)
    assert M.find_msg_dir() == REPO / "msg_defs" / "amscr_msgs" / "msg"
    monkeypatch.setenv(M.MSG_DIR_ENV, str(tmp_path))
    with pytest.raises(BagTypeError, match="holds no .msg file"):
        M.find_msg_dir()
    (tmp_path / "Ping.msg").write_text("uint32 seq\n")
    assert M.find_msg_dir() == tmp_path
    assert "amscr_msgs/msg/Ping" in M.new_typestore().fielddefs
    (tmp_path / "Bad.msg").write_text("float64[ x\n")
    with pytest.raises(BagTypeError, match=r"Bad\.msg: Could not parse") as info:
        M.load_msg_types(tmp_path)
    assert "\n" not in str(info.value)
    (tmp_path / "Bad.msg").write_text("Hedaer header  # a typo of a type\n")
    with pytest.raises(BagTypeError, match=r"Bad\.msg: field 'header' has unknown type"):
        M.new_typestore()


def test_cdr_round_trip_every_builder() -> None:
    t = 1_234_567_890_123
    messages = [
        M.make_field_request(t, 30e3, -1.5),
        M.make_field_state(t, 30e3, 0.5),
        M.make_coil_currents(t, measured=[1.0, 2.0, 3.0], saturated=True, saturation_scale=0.5),
        M.make_posture(t, [0.1, 0.2]),
        M.make_tip_measurement(t, 0.3, valid=False, reason="no robot found"),
        M.make_experiment_event(t, 3, "sweep", "abort", detail="estop"),
        M.make_image(t, np.zeros((48, 64), np.uint8)),
        M.make_camera_info(t, 64, 48, fx=1.0, fy=1.0, cx=0.0, cy=0.0),
        M.make_line_strip_marker(t, [0.0], [0.0]),
        M.make_diagnostic_array(t, [{"name": "x"}]),
    ]
    for msg in messages:
        back = M.deserialize(M.serialize(msg), M.msgtype_of(msg))
        assert M.stamp_ns(back) == t
        assert M.serialize(back) == M.serialize(msg)
    state = messages[1]
    assert np.isclose(state.field_a_per_m.x, -30e3 * np.sin(0.5))
    assert np.isclose(state.field_a_per_m.y, 30e3 * np.cos(0.5))
    assert messages[3].tip_angle_rad == 0.2  # defaults to the last segment angle


def test_trailing_bytes_tolerated() -> None:
    """Rclpy's serialize_message can hand back a few bytes more than the message."""
    cdr = M.serialize(M.make_posture(5, [0.1, 0.2], snapped=True))
    back = M.deserialize(cdr + b"\x7f\x00\x00\x87\xbe\x56\x10\x00", "amscr_msgs/msg/Posture")
    assert back.snapped and M.stamp_ns(back) == 5
    with pytest.raises(BagTypeError, match="size mismatch"):
        M.deserialize(cdr + bytes(64), "amscr_msgs/msg/Posture")


def test_builders_validate_input() -> None:
    # the structure is checked, not the physics (a negative magnitude is a request the
    # coil driver refuses; the builders make it, for the tests of that refusal)
    assert M.make_field_request(0, -1.0, 0.0).magnitude_a_per_m == -1.0
    with pytest.raises(ValueError, match="t_ns must be in"):
        M.make_field_request(-1, 1.0, 0.0)
    with pytest.raises(ValueError, match="does not fit builtin_interfaces/Time"):
        M.make_header(2**31 * 10**9)
    with pytest.raises(ValueError, match="shape_x and shape_y must have the same length"):
        M.make_posture(0, [0.1], shape_x=[0.0, 1.0], shape_y=[0.0])
    with pytest.raises(ValueError, match="has no field"):
        M.make_message("std_msgs/msg/Header", stamp_ns=3)
    with pytest.raises(ValueError, match="expected 3 values"):
        M.make_coil_currents(0, measured=[1.0, 2.0])
    with pytest.raises(ValueError, match="mono8"):
        M.make_image(0, np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(BagTypeError, match="unknown message type"):
        M.make_message("amscr_msgs/msg/Nope")
    with pytest.raises(BagTypeError, match="cannot deserialize"):
        M.deserialize(b"\x00\x01\x00\x00\x01", "amscr_msgs/msg/Posture")
    with pytest.raises(BagTypeError, match="not a rosbags message"):
        M.serialize(object())


def test_no_ros_needed() -> None:
    """The bag tools import neither rclpy nor any ROS package; topics.py imports nothing."""
    code = (
        "import sys\n"
        "sys.modules['rclpy'] = None\n"  # importing rclpy now fails
        "import amscr_ros.bags.topics\n"
        "assert 'rosbags' not in sys.modules and 'numpy' not in sys.modules\n"
        "import amscr_ros.bags.types, amscr_ros.bags.writer, amscr_ros.bags.reader\n"
        "import amscr_ros.bags.replay\n"
        "amscr_ros.bags.types.get_typestore()\n"
        "ros = sorted(m for m, v in sys.modules.items() if v is not None and m.split('.')[0] in "
        "{'rclpy', 'rosidl_runtime_py', 'rosbag2_py', 'std_msgs', 'sensor_msgs'})\n"
        "assert not ros, ros\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, timeout=60)


def test_public_surface() -> None:
    """Everything a caller needs comes from ``amscr_ros.bags``; every error is a BagError."""
    import amscr_ros.bags as bags
    from amscr_ros.errors import AmscrError

    assert set(bags.__all__) == set(bags._EXPORTS) | {
        name for name in bags.__all__ if name.startswith("Bag") and name.endswith("Error")
    }
    for name in bags.__all__:
        assert getattr(bags, name) is not None, name
    assert bags.open_bag is __import__("amscr_ros.bags.reader").bags.reader.open_bag
    for error in (bags.BagInputError, bags.BagReadError, bags.BagWriteError, bags.BagTypeError):
        assert issubclass(error, bags.BagError) and issubclass(error, AmscrError)
    assert issubclass(bags.BagInputError, ValueError)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        bags.nope  # noqa: B018
    with pytest.raises(bags.BagError, match="t_ns must be"):
        M.make_field_request(-5, 1.0, 0.0)
