"""predictor node.

Postures equal model.respond for the same field history, snaps flagged, marker, latency.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import FieldRequest, FieldState, Posture  # noqa: E402
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.config_paths import config_path  # noqa: E402
from amscr_ros.model import respond  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.predictor import PredictorConfigError, PredictorNode  # noqa: E402
from amscr_ros.rig.coils import in_plane_field  # noqa: E402

pytestmark = pytest.mark.ros

FIELD = 30_000.0
TIP_TOL_RAD = 1e-9


def history() -> tuple[np.ndarray, np.ndarray]:
    """Directions (rad) and magnitudes (A/m) of the fields sent.

    Ramp up at 0 deg, +240 -> -240 -> 0 deg (four snaps), then a few fields at other
    magnitudes (the live continuation instead of the table).
    """
    deg = np.concatenate(
        [np.arange(0, 241, 5), np.arange(235, -241, -5), np.arange(-235, 1, 5), [10, 20, 30, 30]]
    )
    mags = np.full(deg.size, FIELD)
    mags[:3] = (10_000.0, 20_000.0, FIELD)
    deg[:3] = 0.0
    mags[-4:] = (25_000.0, 20_000.0, 20_000.0, FIELD)
    return np.radians(deg), mags


class Postures:
    """Postures received by the probe node, with their arrival time (perf_counter, s)."""

    def __init__(self, graph) -> None:
        self.items: list[tuple[float, Posture]] = []
        self.lock = threading.Lock()
        graph.probe.node.create_subscription(
            Posture,
            topics.PREDICTED_POSTURE,
            self._on_msg,
            common.qos_for(topics.PREDICTED_POSTURE),
        )

    def _on_msg(self, msg: Posture) -> None:
        t = time.perf_counter()
        with self.lock:
            self.items.append((t, msg))

    def __len__(self) -> int:
        with self.lock:
            return len(self.items)


def start(graph, **overrides: object) -> tuple[PredictorNode, Postures, object]:
    node = graph.add(
        PredictorNode(
            context=graph.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
    )
    postures = Postures(graph)
    graph.probe.listen(Marker, topics.PREDICTOR_MARKER, common.qos_for(topics.PREDICTOR_MARKER))
    topic = overrides.get("field_topic", topics.FIELD_APPLIED)
    msg_type = FieldState if topic == topics.FIELD_APPLIED else FieldRequest
    pub = graph.probe.node.create_publisher(msg_type, topic, common.qos_for(topic))
    graph.start()
    graph.wait_matched(pub)
    return node, postures, pub


def field_state(graph, magnitude: float, direction: float) -> FieldState:
    stamp = graph.probe.node.get_clock().now().to_msg()
    return convert.field_state(in_plane_field(magnitude, direction), magnitude, direction, stamp)


def test_postures_follow_respond_with_snaps_and_marker(graph) -> None:
    node, postures, pub = start(graph)
    phis, mags = history()
    sent = []
    for k, (phi, mag) in enumerate(zip(phis, mags, strict=True)):
        t = time.perf_counter()
        pub.publish(field_state(graph, float(mag), float(phi)))
        sent.append(t)
        # one field in flight: none dropped
        graph.wait_for(lambda k=k: len(postures) > k, what=f"posture {k}")
    got = [msg for _, msg in postures.items]
    assert len(got) == phis.size

    ref = respond(node.robot, phis, mags)
    tips = np.array([m.tip_angle_rad for m in got])
    np.testing.assert_allclose(tips, ref.tip_rad, atol=TIP_TOL_RAD, rtol=0.0)
    np.testing.assert_allclose(
        np.array([m.segment_angles_rad for m in got]), ref.theta, atol=TIP_TOL_RAD, rtol=0.0
    )
    assert [m.field_direction_rad for m in got] == phis.tolist()
    assert [m.field_magnitude_a_per_m for m in got] == mags.tolist()
    # a snap between waypoints i and i + 1 flags the posture of waypoint i + 1
    expected_snaps = sorted(s.segment + 1 for s in ref.snaps)
    assert len(expected_snaps) == 4
    assert [i for i, m in enumerate(got) if m.snapped] == expected_snaps
    np.testing.assert_array_equal([m.branch for m in got], ref.branch)
    assert all(
        m.stable and math.isnan(m.stability_margin) for m in got
    )  # publish_margin false by default
    assert got[-1].header.frame_id == "rig"

    shape = convert.posture_shape(got[-1])
    np.testing.assert_allclose(shape, node.robot.shape(ref.theta[-1]), atol=1e-15)
    marker = graph.wait_for(
        lambda: (
            len(graph.probe.got(topics.PREDICTOR_MARKER)) == phis.size
            and graph.probe.last(topics.PREDICTOR_MARKER)
        ),
        what="one marker per field",
    )
    assert marker.type == Marker.LINE_STRIP and marker.header.frame_id == "rig"
    assert marker.scale.x == pytest.approx(1e-3)
    np.testing.assert_allclose([(p.x, p.y) for p in marker.points], shape, atol=1e-15)
    assert marker.color.a == 1.0

    latency_us = (np.array([t for t, _ in postures.items]) - np.array(sent)) * 1e6
    compute_us = node.compute_times_us()
    print(
        f"\npredictor latency field -> posture: median {np.median(latency_us):.0f} us, "
        f"p90 {np.percentile(latency_us, 90):.0f} us, max {latency_us.max():.0f} us; "
        f"compute median {np.median(compute_us):.0f} us, max {compute_us.max():.0f} us"
    )


def test_field_request_topic_and_margin_at_run_time(graph) -> None:
    node, postures, pub = start(graph, field_topic=topics.FIELD_REQUEST)
    stamp = graph.probe.node.get_clock().now().to_msg()
    pub.publish(convert.field_request(FIELD, math.radians(45.0), stamp))
    graph.wait_for(lambda: len(postures) == 1, what="posture of a FieldRequest")
    first = postures.items[0][1]
    assert first.header.stamp == stamp  # the posture carries its field's stamp
    assert math.isnan(first.stability_margin)

    assert node.set_parameters([Parameter("publish_margin", value=True)])[0].successful
    pub.publish(convert.field_request(FIELD, math.radians(90.0), stamp))
    graph.wait_for(lambda: len(postures) == 2, what="posture with margin")
    second = postures.items[1][1]
    assert second.stability_margin > 0.0
    assert second.stability_margin == pytest.approx(node.predictor.follower.margin, rel=1e-12)

    assert not node.set_parameters([Parameter("robot", value="linear_optimal")])[
        0
    ].successful  # read-only
    # bad fields are dropped and change nothing
    pub.publish(convert.field_request(-5.0, 0.0, stamp))
    pub.publish(convert.field_request(FIELD, math.radians(90.0), stamp))
    graph.wait_for(lambda: len(postures) == 3, what="posture after a rejected field")
    assert postures.items[2][1].tip_angle_rad == second.tip_angle_rad


def test_invalid_field_topic_names_the_parameter(ros_context) -> None:
    with pytest.raises(PredictorConfigError, match="field_topic must be one of"):
        PredictorNode(
            context=ros_context,
            parameter_overrides=[Parameter("field_topic", value="/camera/image_raw")],
        )


def test_config_file_declares_only_known_parameters(graph) -> None:
    path = config_path("nodes", "predictor.yaml")
    values = parameter_dict_from_yaml_file(str(path), target_nodes=["predictor"])
    node = graph.add(
        PredictorNode(
            context=graph.context,
            parameter_overrides=[Parameter.from_parameter_msg(m) for m in values.values()],
        )
    )
    assert [name for name in values if not node.has_parameter(name)] == []
    assert "predictor/set_parameters" in {
        srv.srv_name for srv in node.services
    }  # ros2 param works
    assert node.get_parameter("table_magnitude_a_per_m").value == node.robot.params.field_a_per_m
    assert all(
        node.describe_parameter(n).read_only
        for n in ("robot", "table_magnitude_a_per_m", "field_topic")
    )
    assert not node.describe_parameter("publish_margin").read_only


def test_a_damaged_cache_is_rebuilt_at_start(
    graph, tmp_path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A truncated cache file (EOFError in np.load) used to crash the node at start."""
    from amscr_ros.model import branches
    from amscr_ros.rig.robot_config import load_robot

    monkeypatch.setenv("AMSCR_CACHE_DIR", str(tmp_path))
    robot = load_robot("conventional")
    good = branches.cached_table(robot, robot.params.field_a_per_m)
    data = good.path.read_bytes()
    good.path.write_bytes(data[: len(data) // 3])
    node, postures, pub = start(graph)
    assert branches.BranchTable.load(good.path, good.table.key) is not None  # rewritten
    np.testing.assert_array_equal(node.table.theta, good.table.theta)
    pub.publish(field_state(graph, FIELD, math.radians(30.0)))
    graph.wait_for(lambda: len(postures) == 1, what="a posture after the rebuild")
