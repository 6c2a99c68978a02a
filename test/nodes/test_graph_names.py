"""Names and QoS of the graph: relative names move a whole rig; sensor streams are reliable.

Two rigs (coil driver, simulated rig, predictor each) run side by side in one domain,
under ``/rig1`` and ``/rig2``: what is asked of one never reaches the other, topics and
services alike. The camera publishes reliable (REP 2003), so a reliable subscriber gets
its frames, and the sensor-data subscribers of the graph (best effort) get them too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import CoilCurrents, FieldRequest, Posture  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from amscr_ros.bags import DEFAULT_TOPICS, topics  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.coil_driver import CoilDriverNode  # noqa: E402
from amscr_ros.nodes.predictor import PredictorNode  # noqa: E402
from amscr_ros.nodes.rig_sim import RigSimNode  # noqa: E402

pytestmark = pytest.mark.ros

FIELD = 30_000.0
RIGS = ("/rig1", "/rig2")


def params(**values: object) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def test_every_topic_name_is_relative() -> None:
    assert [s.name for s in DEFAULT_TOPICS if s.name.startswith("/") or not s.name] == []


def test_two_namespaced_rigs_side_by_side_without_cross_talk(graph) -> None:
    probe = graph.probe
    rigs = {}
    for ns in RIGS:
        driver = graph.add(
            CoilDriverNode(
                context=graph.context,
                namespace=ns,
                parameter_overrides=params(ramp_tau_s=0.002, command_timeout_s=30.0),
            )
        )
        graph.add(
            RigSimNode(context=graph.context, namespace=ns, parameter_overrides=params(fps=5.0))
        )
        graph.add(PredictorNode(context=graph.context, namespace=ns))
        for topic, msg_type in (
            (topics.COIL_CURRENTS, CoilCurrents),
            (topics.TRUE_POSTURE, Posture),
            (topics.PREDICTED_POSTURE, Posture),
            (topics.FIELD_REQUEST, FieldRequest),
        ):
            probe.listen(msg_type, f"{ns}/{topic}", common.subscription_qos(topic))
        rigs[ns] = {
            "driver": driver,
            "request": probe.node.create_publisher(
                FieldRequest,
                f"{ns}/{topics.FIELD_REQUEST}",
                common.publisher_qos(topics.FIELD_REQUEST),
            ),
            "estop": probe.node.create_client(Trigger, f"{ns}/coil_driver/emergency_stop"),
        }
    # a lifecycle driver starts unconfigured: configure and activate it (in this process)
    for ns in RIGS:
        assert rigs[ns]["driver"].trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert rigs[ns]["driver"].trigger_activate() == TransitionCallbackReturn.SUCCESS
    graph.start()
    for ns in RIGS:
        graph.wait_matched(rigs[ns]["request"], count=2)  # its driver and the probe
        graph.wait_for(lambda ns=ns: probe.last(f"{ns}/{topics.COIL_CURRENTS}"), what=ns)
        assert rigs[ns]["driver"].get_fully_qualified_name() == f"{ns}/coil_driver"

    # a field for rig1 only: rig1's coils, robot and prediction follow, rig2 stays at rest
    phi = math.radians(60.0)
    stamp = probe.node.get_clock().now().to_msg()
    rigs["/rig1"]["request"].publish(convert.field_request(FIELD, phi, stamp))
    graph.wait_for(
        lambda: np.linalg.norm(probe.last(f"/rig1/{topics.COIL_CURRENTS}").measured_a) > 1.0,
        what="rig1's currents",
    )
    graph.wait_for(
        lambda: probe.last(f"/rig1/{topics.TRUE_POSTURE}").tip_angle_rad > math.radians(5.0),
        what="rig1's robot to bend",
    )
    graph.wait_for(
        lambda: probe.last(f"/rig1/{topics.PREDICTED_POSTURE}").tip_angle_rad > math.radians(5.0),
        what="rig1's prediction to bend",
    )
    assert probe.got(f"/rig2/{topics.FIELD_REQUEST}") == []
    assert np.all(np.asarray(probe.last(f"/rig2/{topics.COIL_CURRENTS}").measured_a) == 0.0)
    assert probe.last(f"/rig2/{topics.TRUE_POSTURE}").tip_angle_rad == 0.0

    # services are per rig too: rig2's emergency stop leaves rig1 enabled and energized
    reply = graph.call(rigs["/rig2"]["estop"], Trigger.Request())
    assert reply.success, reply.message
    graph.wait_for(
        lambda: probe.last(f"/rig2/{topics.COIL_CURRENTS}").state == CoilCurrents.STATE_ESTOP,
        what="rig2 in e-stop",
    )
    probe.clear(f"/rig1/{topics.COIL_CURRENTS}")
    last = graph.wait_for(
        lambda: probe.last(f"/rig1/{topics.COIL_CURRENTS}"), what="rig1's currents after"
    )
    assert last.state == CoilCurrents.STATE_ENABLED
    assert np.linalg.norm(last.measured_a) > 1.0


def test_a_reliable_subscriber_receives_camera_frames(graph) -> None:
    graph.add(RigSimNode(context=graph.context, parameter_overrides=params(fps=10.0)))
    reliable = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
    graph.probe.listen(Image, topics.CAMERA_IMAGE, reliable)
    graph.probe.node.create_subscription(
        Image, topics.CAMERA_IMAGE, lambda msg: None, common.subscription_qos(topics.CAMERA_IMAGE)
    )  # a consumer with the sensor-data profile at the same time
    graph.start()
    frames = graph.wait_for(
        lambda: (
            len(graph.probe.got(topics.CAMERA_IMAGE)) >= 3 and graph.probe.got(topics.CAMERA_IMAGE)
        ),
        timeout=30.0,
        what="three frames on a reliable subscription",
    )
    assert frames[0].encoding == "mono8" and frames[0].width > 0
    (info,) = graph.probe.node.get_publishers_info_by_topic(f"/{topics.CAMERA_IMAGE}")
    assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    subs = graph.probe.node.get_subscriptions_info_by_topic(f"/{topics.CAMERA_IMAGE}")
    assert {s.qos_profile.reliability for s in subs} == {
        ReliabilityPolicy.RELIABLE,
        ReliabilityPolicy.BEST_EFFORT,
    }


@pytest.mark.parametrize(
    ("topic", "published", "subscribed"),
    [
        (topics.CAMERA_IMAGE, ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT),
        (topics.CAMERA_INFO, ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT),
        (
            "/rig2/" + topics.CAMERA_IMAGE,
            ReliabilityPolicy.RELIABLE,
            ReliabilityPolicy.BEST_EFFORT,
        ),
        (topics.FIELD_REQUEST, ReliabilityPolicy.RELIABLE, ReliabilityPolicy.RELIABLE),
        (topics.COIL_CURRENTS, ReliabilityPolicy.RELIABLE, ReliabilityPolicy.RELIABLE),
    ],
)
def test_qos_of_the_topics(topic: str, published: int, subscribed: int) -> None:
    assert common.publisher_qos(topic).reliability == published
    assert common.subscription_qos(topic).reliability == subscribed
