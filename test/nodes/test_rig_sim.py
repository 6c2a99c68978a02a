"""rig_sim on its own: the supplies' watchdog, refused currents, its own simulated time."""

from __future__ import annotations

import math
import time

import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import CoilCurrents, Posture  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.rig_sim import RigSimNode  # noqa: E402
from amscr_ros.params import ParameterError  # noqa: E402
from amscr_ros.rig import in_plane_field, load_rig_config  # noqa: E402

pytestmark = pytest.mark.ros

FIELD = 30_000.0
K_INV = load_rig_config().calibration.inverse


def params(**values: object) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def currents(node, values) -> CoilCurrents:
    msg = CoilCurrents()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.state = CoilCurrents.STATE_ENABLED
    msg.requested_a = msg.commanded_a = msg.measured_a = [float(v) for v in values]
    msg.saturation_scale = 1.0
    return msg


def start(graph, **overrides: object):
    node = graph.add(RigSimNode(context=graph.context, parameter_overrides=params(**overrides)))
    probe = graph.probe
    probe.listen(Posture, topics.TRUE_POSTURE, common.RELIABLE_QOS)
    pub = probe.node.create_publisher(CoilCurrents, topics.COIL_CURRENTS, common.RELIABLE_QOS)
    graph.start()
    graph.wait_matched(pub)
    return node, pub


def at_field(graph, magnitude: float, what: str) -> Posture:
    return graph.wait_for(
        lambda: (
            (p := graph.probe.last(topics.TRUE_POSTURE))
            and p.field_magnitude_a_per_m == pytest.approx(magnitude, abs=1e-6)
            and p
        ),
        timeout=10.0,
        what=what,
    )


def test_stale_currents_are_the_driver_gone_and_the_field_goes_to_zero(graph) -> None:
    node, pub = start(graph, driver_timeout_s=0.3, plant_rate_hz=200.0)
    on = K_INV @ in_plane_field(FIELD, math.radians(60.0))
    pub.publish(currents(graph.probe.node, on))
    bent = at_field(graph, FIELD, "the robot at 30 kA/m")
    assert abs(bent.tip_angle_rad) > 0.5
    # the driver goes silent (killed): after driver_timeout_s the field is zero
    straight = at_field(graph, 0.0, "the field at 0 after the driver went silent")
    assert node.diagnostics.status().message.startswith("no coil currents for")
    assert straight.field_magnitude_a_per_m == 0.0
    pub.publish(currents(graph.probe.node, on))  # it comes back: the field returns
    at_field(graph, FIELD, "the field back with fresh currents")


def test_a_huge_finite_current_message_does_not_stop_the_output(graph) -> None:
    node, pub = start(graph, driver_timeout_s=10.0, plant_rate_hz=200.0)
    on = K_INV @ in_plane_field(FIELD, 0.4)
    pub.publish(currents(graph.probe.node, on))
    at_field(graph, FIELD, "the robot at 30 kA/m")
    for bad in ([1e300, 0.0, 0.0], [0.0, -1e12, 0.0], [25.0, 0.0, 0.0]):
        pub.publish(currents(graph.probe.node, bad))
    graph.wait_for(
        lambda: node.diagnostics.dropped_count("coil currents (refused)") == 3,
        what="three refused messages",
    )
    n = len(graph.probe.got(topics.TRUE_POSTURE))
    graph.wait_for(
        lambda: len(graph.probe.got(topics.TRUE_POSTURE)) >= n + 20, what="postures go on"
    )
    last = graph.probe.last(topics.TRUE_POSTURE)
    assert last.field_magnitude_a_per_m == pytest.approx(FIELD)  # the previous field stays


def test_publishes_its_own_clock_faster_than_real_time(graph) -> None:
    start(graph, publish_clock=True, time_scale=5.0, clock_rate_hz=100.0, driver_timeout_s=10.0)
    got: list[tuple[float, int]] = []
    graph.probe.node.create_subscription(
        Clock,
        "/clock",
        lambda m: got.append((time.monotonic(), convert.ns_from_stamp(m.clock))),
        QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT),
    )
    graph.wait_for(
        lambda: len(got) >= 2 and got[-1][0] - got[0][0] > 1.0, what="a second of /clock"
    )
    (w0, c0), (w1, c1) = got[0], got[-1]
    assert all(b[1] > a[1] for a, b in zip(got, got[1:], strict=False))  # always forward
    assert (c1 - c0) * 1e-9 / (w1 - w0) > 2.0  # about 5 x real time
    posture = graph.wait_for(lambda: graph.probe.last(topics.TRUE_POSTURE), what="a posture")
    assert abs(convert.ns_from_stamp(posture.header.stamp) - got[-1][1]) < 60e9  # its time base


def test_time_scale_needs_publish_clock(ros_context) -> None:
    with pytest.raises(ParameterError, match="time_scale=5 needs publish_clock"):
        RigSimNode(context=ros_context, parameter_overrides=params(time_scale=5.0))
