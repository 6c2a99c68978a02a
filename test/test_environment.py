"""Smoke tests of the set-up.

ROS 2 on loopback, amscr_msgs, console scripts, and a core that does not need ROS.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

NODE_SCRIPTS = ("coil_driver", "rig_sim", "camera", "tracker", "predictor", "recorder", "sweep")
# The layers below nodes/ and cli (architecture.md): none of them may import rclpy.
CORE_MODULES = ("amscr_ros.model", "amscr_ros.rig", "amscr_ros.vision", "amscr_ros.bags")
RECEIVE_TIMEOUT_S = 20.0


def test_session_environment_is_loopback_and_private() -> None:
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 0 <= int(os.environ["ROS_DOMAIN_ID"]) <= 101


@pytest.mark.ros
def test_field_request_round_trip_on_loopback() -> None:
    """Two nodes in one context: a FieldRequest goes through DDS and comes back intact."""
    import rclpy
    from amscr_msgs.msg import FieldRequest
    from rclpy.executors import SingleThreadedExecutor

    topic = f"amscr_env_smoke_{uuid.uuid4().hex[:8]}"
    context = rclpy.Context()
    rclpy.init(context=context)
    received: list[FieldRequest] = []
    executor = SingleThreadedExecutor(context=context)
    try:
        talker = rclpy.create_node("amscr_env_talker", context=context)
        listener = rclpy.create_node("amscr_env_listener", context=context)
        publisher = talker.create_publisher(FieldRequest, topic, 10)
        listener.create_subscription(FieldRequest, topic, received.append, 10)
        executor.add_node(talker)
        executor.add_node(listener)

        sent = FieldRequest()
        sent.header.frame_id = "rig"
        sent.magnitude_a_per_m = 30_000.0
        sent.direction_rad = 1.25
        deadline = time.monotonic() + RECEIVE_TIMEOUT_S
        while not received and time.monotonic() < deadline:
            # Publish until discovery has matched the two endpoints.
            publisher.publish(sent)
            executor.spin_once(timeout_sec=0.1)
        assert received, f"no FieldRequest received on /{topic} within {RECEIVE_TIMEOUT_S} s"
        got = received[0]
        assert got.header.frame_id == "rig"
        assert got.magnitude_a_per_m == 30_000.0
        assert got.direction_rad == 1.25
    finally:
        executor.shutdown()
        rclpy.try_shutdown(context=context)


@pytest.mark.ros
def test_message_packages_import() -> None:
    import diagnostic_msgs.msg  # noqa: F401
    import geometry_msgs.msg  # noqa: F401
    import sensor_msgs.msg  # noqa: F401
    import std_msgs.msg  # noqa: F401
    import std_srvs.srv  # noqa: F401
    import visualization_msgs.msg  # noqa: F401
    from amscr_msgs.msg import (  # noqa: F401
        CoilCurrents,
        ExperimentEvent,
        FieldRequest,
        FieldState,
        Posture,
        TipMeasurement,
    )


@pytest.mark.parametrize("module", CORE_MODULES)
def test_core_imports_without_rclpy(module: str) -> None:
    """The core loads in a fresh interpreter where rclpy cannot be imported at all."""
    if importlib.util.find_spec(module) is None:
        pytest.skip(f"{module} does not exist yet")
    code = (
        "import sys\n"
        "sys.modules['rclpy'] = None  # any `import rclpy` now raises ImportError\n"
        f"import {module}\n"
        "ros = ('rclpy', 'rosidl_runtime_py')\n"
        "loaded = sorted(m for m in sys.modules if m.split('.')[0] in ros)\n"
        "assert loaded == ['rclpy'], loaded\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert result.returncode == 0, f"importing {module} needs ROS:\n{result.stderr}"


def test_console_scripts_installed() -> None:
    """`pip install -e .` put the CLI and node entry points next to this Python."""
    if sys.prefix == sys.base_prefix:
        pytest.skip("not running in a venv (make test runs .venv/bin/python)")
    bindir = Path(sys.executable).parent
    missing = [name for name in ("amscr", *NODE_SCRIPTS) if not (bindir / name).exists()]
    assert not missing, f"missing in {bindir}: {missing} (run `make setup`)"
