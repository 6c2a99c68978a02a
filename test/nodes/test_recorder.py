"""recorder node.

Raw CDR straight into a rosbag2 MCAP bag, start/stop services, finished on shutdown and
SIGTERM.
"""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import ExperimentEvent, FieldRequest  # noqa: E402
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from amscr_ros.bags import (  # noqa: E402
    absolute_topic,
    open_bag,
    topics,
)
from amscr_ros.bringup import NodeSpec  # noqa: E402
from amscr_ros.config_paths import config_path  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.recorder import (  # noqa: E402
    RECORDING_DEPTH,
    RecorderConfigError,
    RecorderNode,
    recording_qos,
)

pytestmark = pytest.mark.ros

RECORDED = (
    topics.FIELD_REQUEST,
    topics.CAMERA_IMAGE,
    topics.EXPERIMENT_EVENTS,
    topics.PREDICTOR_MARKER,
)
COUNTS = {
    topics.FIELD_REQUEST: 20,
    topics.CAMERA_IMAGE: 5,
    topics.EXPERIMENT_EVENTS: 3,
    topics.PREDICTOR_MARKER: 4,
}


def recorder(graph, tmp_path: Path, **overrides: object) -> RecorderNode:
    values = {
        "topics": list(RECORDED),
        "output_dir": str(tmp_path),
        "bag_name": "run",
        "autostart": False,
        **overrides,
    }
    return graph.add(
        RecorderNode(
            context=graph.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
        )
    )


def frame(k: int) -> np.ndarray:
    return ((np.arange(48 * 64).reshape(48, 64) + 7 * k) % 256).astype(np.uint8)


def mono8(pixels: np.ndarray, stamp) -> Image:
    msg = Image(
        height=pixels.shape[0], width=pixels.shape[1], encoding="mono8", step=pixels.shape[1]
    )
    msg.header.stamp, msg.header.frame_id = stamp, "camera"
    msg.data = pixels.tobytes()
    return msg


class Publishers:
    """One publisher per recorded topic on the probe node, with the topic's QoS."""

    TYPES = {
        topics.FIELD_REQUEST: FieldRequest,
        topics.CAMERA_IMAGE: Image,
        topics.EXPERIMENT_EVENTS: ExperimentEvent,
        topics.PREDICTOR_MARKER: Marker,
    }

    def __init__(self, graph, names=RECORDED) -> None:
        self.graph = graph
        node = graph.probe.node
        self.pubs = {t: node.create_publisher(self.TYPES[t], t, common.qos_for(t)) for t in names}

    def wait_matched(self) -> None:
        for pub in self.pubs.values():
            self.graph.wait_matched(pub)

    def publish(self, topic: str, k: int) -> None:
        stamp = self.graph.probe.node.get_clock().now().to_msg()
        if topic == topics.FIELD_REQUEST:
            msg = convert.field_request(30_000.0, 0.01 * k, stamp)
        elif topic == topics.CAMERA_IMAGE:
            msg = mono8(frame(k), stamp)
        elif topic == topics.EXPERIMENT_EVENTS:
            msg = ExperimentEvent(
                kind=ExperimentEvent.KIND_PHASE, experiment="test", phase=f"phase {k}"
            )
        else:
            msg = convert.line_strip_marker(
                np.array([[0.0, 0.0], [0.0, 0.001 * (k + 1)]]), stamp=stamp
            )
        self.pubs[topic].publish(msg)

    def publish_all(self, node: RecorderNode, counts: dict[str, int]) -> None:
        """Publish ``counts`` messages per topic.

        Each is acknowledged by the recorder before the next.
        """
        for topic, n in counts.items():
            for k in range(n):
                before = node.counts()[absolute_topic(topic)]
                self.publish(topic, k)
                self.graph.wait_for(
                    lambda topic=topic, before=before: (
                        node.counts()[absolute_topic(topic)] > before
                    ),
                    what=f"{topic} message {k} recorded",
                )


def trigger(graph, name: str) -> Trigger.Response:
    """Call ``/recorder/<name>`` through one client per service and graph.

    (With a new client per call, several clients of one service accumulate on the probe
    node; under load a call was once answered as if its request had been handled twice.)
    """
    clients = graph.__dict__.setdefault("_trigger_clients", {})
    if name not in clients:
        clients[name] = graph.probe.node.create_client(Trigger, f"/recorder/{name}")
    return graph.call(clients[name], Trigger.Request())


def test_start_record_stop_and_read_back_with_three_readers(graph, tmp_path: Path) -> None:
    node = recorder(graph, tmp_path, compression="zstd")
    pubs = Publishers(graph)
    graph.start()
    pubs.wait_matched()
    assert not node.recording
    pubs.publish(topics.FIELD_REQUEST, 99)  # before start: dropped
    assert not trigger(graph, "stop").success  # nothing to stop

    started = trigger(graph, "start")
    assert started.success and str(tmp_path / "run") in started.message
    assert not trigger(graph, "start").success  # already recording
    pubs.publish_all(node, COUNTS)
    stopped = trigger(graph, "stop")
    assert stopped.success, stopped.message
    assert f"{sum(COUNTS.values())} messages" in stopped.message
    assert node.counts() == {absolute_topic(t): n for t, n in COUNTS.items()}

    path = tmp_path / "run"
    assert (path / "metadata.yaml").is_file() and (path / "run.mcap").is_file()
    bag = open_bag(path)
    assert not bag.partial
    assert {name: t.count for name, t in bag.topics.items()} == {
        absolute_topic(t): n for t, n in COUNTS.items()
    }
    # offered QoS, as the camera publishes (REP 2003: reliable, the last 5)
    assert bag.topics[absolute_topic(topics.CAMERA_IMAGE)].reliability == "reliable"
    assert bag.topics[topics.FIELD_REQUEST].reliability == "reliable"
    images = [m.msg for m in bag.messages(topics.CAMERA_IMAGE)]
    assert (images[2].height, images[2].width, images[2].encoding) == (48, 64, "mono8")
    np.testing.assert_array_equal(
        np.asarray(images[2].data, dtype=np.uint8).reshape(48, 64), frame(2)
    )
    fields = [m.msg.direction_rad for m in bag.messages(topics.FIELD_REQUEST)]
    assert fields == pytest.approx(
        [0.01 * k for k in range(COUNTS[topics.FIELD_REQUEST])], abs=1e-15
    )

    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {
            absolute_topic(t): n for t, n in COUNTS.items()
        }
        for conn, _, raw in reader.messages():
            reader.deserialize(
                raw, conn.msgtype
            )  # every message decodes with the embedded schemas

    from mcap.reader import make_reader

    with (path / "run.mcap").open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        by_channel = {
            summary.channels[cid].topic: n
            for cid, n in summary.statistics.channel_message_counts.items()
        }
        assert by_channel == {absolute_topic(t): n for t, n in COUNTS.items()}
        assert all(s.encoding == "ros2msg" and s.data for s in summary.schemas.values())
        assert {summary.channels[cid].message_encoding for cid in summary.channels} == {"cdr"}

    # a second recording gets its own folder (never overwrites)
    assert trigger(graph, "start").success
    assert node.bag_path == tmp_path / "run_2"
    assert trigger(graph, "stop").success
    assert open_bag(tmp_path / "run_2").message_count == 0


def test_autostart_flush_and_close_finish_the_bag(graph, tmp_path: Path) -> None:
    node = recorder(
        graph,
        tmp_path,
        autostart=True,
        bag_name="",
        flush_period_s=0.05,
        topics=[topics.FIELD_REQUEST, topics.CAMERA_IMAGE],
    )
    assert not node.recording  # opens its bag once spinning
    pubs = Publishers(graph, names=(topics.FIELD_REQUEST, topics.CAMERA_IMAGE))
    graph.start()
    graph.wait_for(lambda: node.recording, what="autostart")
    assert node.bag_path.name.startswith("amscr_") and node.bag_path.parent == tmp_path
    pubs.wait_matched()
    pubs.publish_all(node, {topics.FIELD_REQUEST: 6, topics.CAMERA_IMAGE: 2})
    path = node.bag_path
    # flushed while recording: the unfinished bag is readable up to the last flush
    graph.wait_for(
        lambda: open_bag(path, allow_partial=True).message_count == 8,
        what="flushed chunks on disk",
    )
    assert not (path / "metadata.yaml").exists()

    assert not node.set_parameters([Parameter("compression", value="lz4")])[0].successful
    assert not node.set_parameters([Parameter("flush_period_s", value=-1.0)])[0].successful
    assert not node.set_parameters([Parameter("topics", value=[topics.TRACKER_TIP])])[
        0
    ].successful  # read-only
    assert node.set_parameters([Parameter("flush_period_s", value=0.5)])[0].successful

    node.close()  # what run_node does at shutdown
    node.close()
    assert not node.recording and (path / "metadata.yaml").is_file()
    bag = open_bag(path)
    assert (bag.count(topics.FIELD_REQUEST), bag.count(topics.CAMERA_IMAGE)) == (6, 2)


def test_unknown_topic_names_the_parameter(ros_context) -> None:
    with pytest.raises(RecorderConfigError, match="unknown topic '/nope'"):
        RecorderNode(
            context=ros_context, parameter_overrides=[Parameter("topics", value=["/nope"])]
        )


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_finishes_the_bag(start_node, tmp_path: Path, sig: int) -> None:
    """``recorder`` as its own process (main / run_node) ends cleanly on SIGTERM and Ctrl-C.

    The bag is finished.
    """
    bag = tmp_path / "killed"
    proc = start_node(
        NodeSpec(
            "recorder",
            overrides={
                "output_dir": str(tmp_path),
                "bag_name": "killed",
                "topics": [topics.FIELD_REQUEST],
            },
        )
    )
    proc.wait_for(
        lambda: (bag / "killed.mcap").exists(), timeout_s=60.0, what="the recorder's bag"
    )
    proc.signal(sig)
    assert proc.wait_exit(timeout_s=30.0) == 0, proc.output()
    out = proc.output()
    assert (bag / "metadata.yaml").is_file(), out
    assert "finished: 0 messages" in out
    assert open_bag(bag).count(topics.FIELD_REQUEST) == 0


def test_config_file_declares_only_known_parameters(graph) -> None:
    values = parameter_dict_from_yaml_file(
        str(config_path("nodes", "recorder.yaml")), target_nodes=["recorder"]
    )
    values.pop("autostart")  # no bag in bags/ from a test
    node = graph.add(
        RecorderNode(
            context=graph.context,
            parameter_overrides=[Parameter.from_parameter_msg(m) for m in values.values()]
            + [Parameter("autostart", value=False)],
        )
    )
    assert [name for name in values if not node.has_parameter(name)] == []
    assert "recorder/set_parameters" in {srv.srv_name for srv in node.services}  # ros2 param works
    assert [s.name for s in node.specs] == [s.name for s in topics.DEFAULT_TOPICS]
    assert (
        node.describe_parameter("topics").read_only
        and node.describe_parameter("autostart").read_only
    )


def diagnostics_of(node: RecorderNode) -> dict[str, str]:
    status = node._diag.status()
    return {"level": str(status.level[0]), "message": status.message} | {
        kv.key: kv.value for kv in status.values
    }


def test_publish_times_are_the_source_timestamps(graph, tmp_path: Path) -> None:
    """Log time = received (node clock); publish time = the middleware's source timestamp."""
    node = recorder(graph, tmp_path, topics=[topics.FIELD_REQUEST])
    pubs = Publishers(graph, names=(topics.FIELD_REQUEST,))
    graph.start()
    pubs.wait_matched()
    assert trigger(graph, "start").success
    pubs.publish_all(node, {topics.FIELD_REQUEST: 10})
    diag = diagnostics_of(node)
    assert diag["level"] == "0" and "recording to" in diag["message"]
    assert diag["messages"] == "10" and diag[absolute_topic(topics.FIELD_REQUEST)] == "10"
    assert int(diag["bytes written"]) > 0 and diag["write errors"] == "0"
    assert trigger(graph, "stop").success
    records = list(open_bag(tmp_path / "run").records())
    assert len(records) == 10
    # sent before received (same system clock), and a real stamp, not the log time copied
    assert all(0 < r.publish_ns <= r.t_ns for r in records)
    assert any(r.publish_ns != r.t_ns for r in records)


class FullDisk:
    """An unbuffered file that fails with ENOSPC past ``capacity`` bytes (a short write first)."""

    def __init__(self, path: Path, capacity: int) -> None:
        self.file = open(path, "xb", buffering=0)  # noqa: SIM115
        self.capacity = capacity

    def write(self, data) -> int:
        import errno

        room = self.capacity - self.file.tell()
        if room <= 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        return self.file.write(bytes(data)[:room])

    def __getattr__(self, name: str):
        return getattr(self.file, name)


def test_a_full_disk_stops_the_recording_cleanly(graph, tmp_path: Path, monkeypatch) -> None:
    """Disk full: ERROR in the diagnostics, the bag finished with what was written, no crash."""
    from amscr_ros.bags import writer as bag_writer

    monkeypatch.setattr(bag_writer, "_open_exclusive", lambda path: FullDisk(path, 60_000))
    node = recorder(graph, tmp_path, topics=[topics.CAMERA_IMAGE], flush_period_s=0.05)
    pubs = Publishers(graph, names=(topics.CAMERA_IMAGE,))
    graph.start()
    pubs.wait_matched()
    assert trigger(graph, "start").success
    sent = 0
    while node.recording:
        before = node.counts()[absolute_topic(topics.CAMERA_IMAGE)] + node._diag.dropped_count(
            "messages after the write failure"
        )
        pubs.publish(topics.CAMERA_IMAGE, sent)  # 3 kB frames
        sent += 1
        assert sent < 200, "the full disk was never noticed"
        graph.wait_for(
            lambda before=before: (
                node.counts()[absolute_topic(topics.CAMERA_IMAGE)] > before or not node.recording
            ),
            what=f"frame {sent} handled",
        )
    diag = diagnostics_of(node)
    assert diag["level"] == "2", diag
    assert "recording stopped" in diag["message"] and "disk is full" in diag["message"]
    assert "recording stopped" in node.failure
    pubs.publish(topics.CAMERA_IMAGE, sent)
    graph.wait_for(
        lambda: node._diag.dropped_count("messages after the write failure") >= 1,
        what="a frame after the failure counted as dropped",
    )
    kept = node.counts()[absolute_topic(topics.CAMERA_IMAGE)]
    bag = open_bag(tmp_path / "run", allow_partial=True)  # finished, or cut back and readable
    lost = int(diag["messages lost in the failure"])
    assert bag.count(topics.CAMERA_IMAGE) + lost == kept and bag.count(topics.CAMERA_IMAGE) > 5
    assert not trigger(graph, "stop").success  # nothing to stop: it stopped by itself
    monkeypatch.undo()
    assert trigger(graph, "start").success  # a new bag once the disk has room
    assert node.bag_path == tmp_path / "run_2" and diagnostics_of(node)["level"] == "0"
    assert trigger(graph, "stop").success


def test_sigkill_leaves_a_readable_bag(graph, start_node, tmp_path: Path) -> None:
    """A recorder killed without warning: everything up to its last flush is read back."""
    from amscr_ros.bags import salvage_bag

    bag = tmp_path / "killed"
    proc = start_node(
        NodeSpec(
            "recorder",
            overrides={
                "output_dir": str(tmp_path),
                "bag_name": "killed",
                "topics": [topics.FIELD_REQUEST],
                "flush_period_s": 0.05,
            },
        )
    )
    pubs = Publishers(graph, names=(topics.FIELD_REQUEST,))
    graph.start()
    proc.wait_for(lambda: (bag / "killed.mcap").exists(), timeout_s=60.0, what="the bag")
    proc.wait_for(
        lambda: pubs.pubs[topics.FIELD_REQUEST].get_subscription_count() > 0,
        timeout_s=60.0,
        what="the recorder subscribed",
    )
    for k in range(20):  # each one on disk before the next (a reliable keep-last-10 queue)
        pubs.publish(topics.FIELD_REQUEST, k)
        proc.wait_for(
            lambda k=k: open_bag(bag, allow_partial=True).count(topics.FIELD_REQUEST) > k,
            timeout_s=60.0,
            what=f"request {k} flushed to disk",
        )
    proc.signal(signal.SIGKILL)
    proc.wait_exit(timeout_s=30.0)
    assert not (bag / "metadata.yaml").exists()
    partial = open_bag(bag, allow_partial=True)
    assert partial.partial and partial.count(topics.FIELD_REQUEST) == 20 and not partial.damage
    directions = [m.msg.direction_rad for m in partial.messages()]
    assert directions == pytest.approx([0.01 * k for k in range(20)], abs=1e-15)
    result = salvage_bag(bag, tmp_path / "saved")
    assert result.messages == 20 and open_bag(tmp_path / "saved").count(topics.FIELD_REQUEST) == 20


def test_the_recorder_queues_deeper_than_the_nodes_with_the_same_profiles() -> None:
    """A flush that holds the executor must not drop what arrives meanwhile."""
    from amscr_ros.bags import DEFAULT_TOPICS

    for spec in DEFAULT_TOPICS:
        ours, nodes = recording_qos(spec.name), common.subscription_qos(spec.name)
        assert ours.reliability == nodes.reliability and ours.durability == nodes.durability
        assert ours.depth >= min(RECORDING_DEPTH.values()) > nodes.depth, spec.name
