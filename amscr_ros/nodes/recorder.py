"""Node ``recorder``: the graph's topics, serialized as they arrive, into a rosbag2 MCAP bag.

Every topic of ``topics`` is subscribed with ``raw=True`` and its QoS from
:mod:`amscr_ros.nodes.common` (the sensor-data profile for the camera; reliable for the
rest); each message's CDR bytes go straight into
:meth:`amscr_ros.bags.BagWriter.write_serialized` with two times, as rosbag2 Jazzy
records them: the log time is the receive time on the node clock, the publish time the
middleware's source timestamp of the message (rclpy hands it to a callback that takes
the message info; the log time when the middleware gives none). Nothing is ever
deserialized. The topics are recorded under their resolved names (with the node's
namespace). The bag is the rosbag2 layout Jazzy writes (a folder with ``metadata.yaml``
and ``<name>.mcap``, schemas embedded, the offered QoS and type hash of each topic, CRCs),
so ``ros2 bag info``, Foxglove, rosbags and the mcap tools read it.

Recording
---------
With ``autostart`` (default) a bag is opened when the node starts spinning. Otherwise,
and for every further bag, call ``~/start``; ``~/stop`` finishes the bag (MCAP summary
and ``metadata.yaml``) and logs the message count per topic. Subscriptions exist from the
start, so the graph is connected before the first bag opens; messages outside a recording
are dropped.

The bag is ``output_dir/bag_name``; an empty ``bag_name`` (default) is
``amscr_<YYYYmmdd_HHMMSS>`` at the start time; a name already taken gets ``_2``, ``_3``...
(a bag is never overwritten). ``flush_period_s`` bounds what a killed recorder loses:
the open chunk is written to disk and fsynced that often, and a bag that was never
finished is read back with ``open_bag(path, allow_partial=True)`` or made whole with
``amscr salvage``. The bag is finished on ``~/stop``, on :meth:`RecorderNode.close`
(called by :func:`amscr_ros.nodes.common.run_node` at shutdown) and so on Ctrl-C and on
SIGTERM (both end the spin the same way).

Write failures
--------------
A write that fails (a full disk, an I/O error) stops the recording at once: the error is
logged, the bag is finished with what reached the disk (the writer cuts the file back to
its last complete chunk and writes the summary of it; see
:class:`amscr_ros.bags.BagWriter`), the diagnostics go to ERROR with the reason and stay
there, and the messages that arrive afterwards are counted as dropped. ``~/start`` opens
a new bag when the cause is fixed.

Services (std_srvs/Trigger)
---------------------------
``~/start``: open a new bag (refused while recording); ``~/stop``: finish it (refused
when not recording). ``message`` names the bag (and the counts, for stop).

Topics
------
Subscribes the ``topics``; publishes ``diagnostics`` (diagnostic_msgs/DiagnosticArray)
at 1 Hz through :class:`amscr_ros.nodes.common.Diagnostics`: level OK while recording or
idle, ERROR after a write failure (its reason in the message); values: the bag, the
messages written (and per topic), the write rate, the bytes written, the messages lost
in the failure, the write errors, and the messages dropped because nothing was recording
or the recording had failed.

Parameters
----------
Declared from :data:`SPECS` (see docs/parameters.md).
topics (read-only, string array; default all of DEFAULT_TOPICS), autostart (read-only,
true); output_dir ("bags/"), bag_name (""), compression ("none" or "zstd") and
flush_period_s (1.0 s) may change at run time and apply to the next bag (flush_period_s
at once).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from amscr_ros.bags import BagError, BagWriteError, BagWriter
from amscr_ros.bags import topics as topic_table
from amscr_ros.bags.topics import DEFAULT_TOPICS, TopicSpec
from amscr_ros.errors import InputError
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParamSpec

NODE_NAME = "recorder"
COMPRESSIONS = ("none", "zstd")
BAG_PREFIX = "amscr_"
DROPPED_IDLE = "messages while not recording"
DROPPED_FAILED = "messages after the write failure"


class RecorderConfigError(InputError):
    """A recorder parameter is invalid; the message names it and what is allowed."""


def message_class(msgtype: str) -> type:
    """The rclpy message class of a rosbag2 type name (``pkg/msg/Name``)."""
    try:
        return convert.message_class(msgtype)
    except convert.MessageTypeError as err:
        raise RecorderConfigError(str(err)) from err


def resolve_topics(names: Sequence[str]) -> list[TopicSpec]:
    """The :class:`TopicSpec` of each name (default topics only), in the given order, once each."""
    specs: list[TopicSpec] = []
    for name in names:
        spec = topic_table.TOPICS.get(name)
        if spec is None:
            raise RecorderConfigError(
                f"parameter topics: unknown topic {name!r}; known: {', '.join(topic_table.TOPICS)}"
            )
        if spec not in specs:
            specs.append(spec)
    if not specs:
        raise RecorderConfigError("parameter topics: give at least one topic")
    return specs


def _check_bag_name(value: str) -> str | None:
    return "must be a folder name, not a path" if "/" in value or value in (".", "..") else None


def _check_topics(value: list[str]) -> str | None:
    unknown = [name for name in value if name not in topic_table.TOPICS]
    if unknown:
        return f"has unknown topic {unknown[0]!r}; known: {', '.join(topic_table.TOPICS)}"
    return None


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "topics",
        [spec.name for spec in DEFAULT_TOPICS],
        "topics to record (names from amscr_ros.bags.topics)",
        nonempty=True,
        check=_check_topics,
    ),
    ParamSpec("autostart", True, "open a bag at start (else call ~/start)"),
    ParamSpec(
        "output_dir",
        "bags/",
        "folder of the bags (relative: to the working directory)",
        nonempty=True,
        read_only=False,
    ),
    ParamSpec(
        "bag_name",
        "",
        "bag folder name; empty: amscr_<YYYYmmdd_HHMMSS>",
        check=_check_bag_name,
        read_only=False,
    ),
    ParamSpec(
        "compression",
        "none",
        "MCAP chunk compression",
        choices=COMPRESSIONS,
        read_only=False,
    ),
    ParamSpec(
        "flush_period_s",
        1.0,
        "write the open chunk to disk this often (bounds what a crash loses)",
        unit="s",
        low=0.01,
        high=3600.0,
        read_only=False,
    ),
)
"""The node's parameters (see docs/parameters.md)."""


RECORDING_DEPTH = {"sensor": 60, "other": 1000}
"""Queue depths of the recorder's subscriptions: 2 s of frames at 30 fps, 5 s of 200 Hz
states. A flush (compression, write, fsync) holds the executor for tens of ms, longer on
a busy disk; with the nodes' own depths (5 and 10) the messages that arrived meanwhile
were dropped (the node benchmark counted 2 frames and 5 of 2000 currents; with these
depths 0 with zstd, while uncompressed at 9 MB/s a few are still lost upstream of the
queue: `amscr bench --only nodes`, docs/benchmarks.md)."""


def recording_qos(topic: str) -> QoSProfile:
    """The subscription QoS of ``topic`` (:func:`common.subscription_qos`), deeper."""
    base = common.subscription_qos(topic)
    kind = "sensor" if base.reliability == ReliabilityPolicy.BEST_EFFORT else "other"
    return QoSProfile(
        history=base.history,
        depth=max(base.depth, RECORDING_DEPTH[kind]),
        reliability=base.reliability,
        durability=base.durability,
    )


class RecorderNode(Node):
    """The ``recorder`` node (see the module docstring).

    Parameters
    ----------
    node_name : str
        Node name (default ``recorder``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        values = params.declare_parameters(self, SPECS, error=RecorderConfigError)
        self.specs = resolve_topics(values["topics"])
        self._autostart = values["autostart"]
        flush = values["flush_period_s"]
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self._lock = threading.Lock()  # the writer swap vs. the subscription callbacks
        self._writer: BagWriter | None = None
        self._closed = False
        self._started_ns = 0
        self._last_bag: Path | None = None
        self._last_counts: dict[str, int] = {}
        self._last_bytes = 0
        self._failure = ""  # why the last recording stopped by itself ("" if it did not)
        self._lost = 0
        self._write_errors = 0
        self._diag = common.Diagnostics(self, name="recording")
        self._written = self._diag.rate("messages written", 0.0, expected=False)
        self._diag.value("bag", lambda: str(self.bag_path or ""))
        self._diag.value("messages", lambda: sum(self.counts().values()))
        self._diag.value("bytes written", self.bytes_written)
        self._diag.value("messages lost in the failure", lambda: self._lost)
        self._diag.value("write errors", lambda: self._write_errors)
        self._diag.check(self._verdict)
        clock = self.get_clock()
        self.recorded_topics: dict[str, str] = {}  # configured name -> name in the bag
        for spec in self.specs:
            sub = self.create_subscription(
                message_class(spec.msgtype),
                spec.name,
                self._writer_callback(spec.name, clock),
                recording_qos(spec.name),
                raw=True,
            )
            self.recorded_topics[spec.name] = sub.topic_name
        for name in self.recorded_topics.values():
            self._diag.value(name, self._count_of(name))
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self._flush_timer = self.create_timer(flush, self._on_flush)
        self.get_logger().info(
            f"recorder on {len(self.specs)} topics: {', '.join(s.name for s in self.specs)}"
        )
        # autostart from the first spin, not here: a bag is only ever open while the node
        # spins, so a signal during construction cannot leave it unfinished
        self._autostart_timer = (
            self.create_timer(0.0, self._on_autostart) if self._autostart else None
        )

    # -- recording --------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        return self._writer is not None

    @property
    def bag_path(self) -> Path | None:
        """The bag being written, else the last one finished (None before the first)."""
        writer = self._writer
        return writer.path if writer is not None else self._last_bag

    def counts(self) -> dict[str, int]:
        """Messages written per topic (names as in the bag) to the open bag, else the last."""
        writer = self._writer
        return writer.stats() if writer is not None else dict(self._last_counts)

    def _count_of(self, name: str) -> Callable[[], int]:
        return lambda: self.counts().get(name, 0)

    def bytes_written(self) -> int:
        """Size of the open bag's file so far (else of the last bag), bytes."""
        writer = self._writer
        return writer.bytes_written if writer is not None else self._last_bytes

    @property
    def failure(self) -> str:
        """Why the last recording stopped by itself (a write failure); empty if it did not."""
        return self._failure

    def start(self) -> Path:
        """Open a new bag; return its folder.

        Raises
        ------
        BagError
            Already recording, shut down, or the bag cannot be created.
        """
        with self._lock:
            if self._closed:
                raise BagError("recorder is shut down")
            if self._writer is not None:
                raise BagError(f"already recording to {self._writer.path}")
            try:
                path = self._new_bag_path()
            except OSError as err:
                raise BagWriteError(f"cannot create the bag folder: {err}") from err
            compression = self.get_parameter("compression").value
            topics = [(self.recorded_topics[s.name], s.msgtype, s.qos) for s in self.specs]
            self._writer = BagWriter(
                path,
                topics=topics,
                compression=None if compression == "none" else compression,
                custom_data={"recorded_by": f"amscr_ros {self.get_fully_qualified_name()}"},
            )
            self._started_ns = self.get_clock().now().nanoseconds
            self._failure, self._lost, self._write_errors = "", 0, 0
        self.get_logger().info(f"recording {len(self.specs)} topics to {path}")
        return path

    def stop(self) -> tuple[Path, dict[str, int]]:
        """Finish the bag; return its folder and the messages per topic.

        Raises
        ------
        BagError
            Not recording, or the bag could not be finished (the file keeps its flushed chunks).
        """
        with self._lock:
            writer = self._writer
            if writer is None:
                stopped = f" (it stopped: {self._failure})" if self._failure else ""
                raise BagError(f"not recording{stopped}")
            duration_s = (self.get_clock().now().nanoseconds - self._started_ns) * 1e-9
            counts = self._finish_locked(writer)
        per_topic = ", ".join(f"{name}: {n}" for name, n in counts.items())
        self.get_logger().info(
            f"bag {writer.path} finished: {sum(counts.values())} messages "
            f"in {duration_s:.1f} s ({per_topic})"
        )
        return writer.path, counts

    def _finish_locked(self, writer: BagWriter) -> dict[str, int]:
        """Finish ``writer`` (the lock held); its counts. Raises BagError like finish().

        ``recording`` turns False only once the bag is finished and its numbers are kept.
        """
        counts = writer.stats()
        try:
            writer.finish()
        finally:
            self._last_bag, self._last_counts = writer.path, counts
            self._last_bytes = writer.bytes_written
            self._lost = writer.lost_messages
            self._writer = None
        return counts

    def _stop_after_failure(self, writer: BagWriter, err: BagError) -> None:
        """A write failed (the lock held): stop recording, keep what was written, report it."""
        self._failure = str(writer.failure or err)
        self.get_logger().error(f"recording stopped: {self._failure}")
        try:
            self._finish_locked(writer)
        except BagError as finish_err:
            self._failure += f"; {finish_err}"
            self.get_logger().error(f"{finish_err}")
        else:
            self.get_logger().error(
                f"bag {writer.path} finished with the {sum(self._last_counts.values())} messages "
                f"written before the failure ({writer.lost_messages} accepted messages lost); "
                "call ~/start to record a new bag"
            )

    def _new_bag_path(self) -> Path:
        folder = Path(self.get_parameter("output_dir").value).expanduser()
        name = self.get_parameter("bag_name").value or time.strftime(f"{BAG_PREFIX}%Y%m%d_%H%M%S")
        path, k = folder / name, 1
        while path.exists() or path.is_symlink():
            k += 1
            path = folder / f"{name}_{k}"
        if k > 1:
            self.get_logger().warning(f"bag {folder / name} exists; recording to {path} instead")
        folder.mkdir(parents=True, exist_ok=True)
        return path

    def _writer_callback(self, topic: str, clock: Any) -> Any:
        lock = self._lock
        diag, written = self._diag, self._written

        def write(data: bytes, info: Any) -> None:
            # two parameters: rclpy passes the message info (middleware timestamps)
            t_ns = clock.now().nanoseconds
            sent = info.get("source_timestamp") if isinstance(info, dict) else None
            with lock:
                writer = self._writer
                if writer is None:
                    diag.dropped(DROPPED_FAILED if self._failure else DROPPED_IDLE)
                    return
                name = self.recorded_topics[topic]
                try:
                    writer.write_serialized(name, t_ns, data, publish_ns=sent or None)
                except BagError as err:
                    if writer.failure is not None:
                        self._stop_after_failure(writer, err)
                    else:  # this message only (not CDR, say): count it, keep recording
                        self._write_errors += 1
                        self.get_logger().error(f"{err}", throttle_duration_sec=1.0)
                    return
                written.tick()

        return write

    # -- services and timers ----------------------------------------------------------
    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            path = self.start()
        except BagError as err:
            response.success, response.message = False, f"cannot start: {err}"
            self.get_logger().warning(f"service ~/start refused: {response.message}")
        else:
            response.success, response.message = True, f"recording to {path}"
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            path, counts = self.stop()
        except BagError as err:
            response.success, response.message = False, f"cannot stop: {err}"
            self.get_logger().warning(f"service ~/stop refused: {response.message}")
        else:
            response.success = True
            response.message = (
                f"bag {path}: {sum(counts.values())} messages on {len(counts)} topics"
            )
        return response

    def _on_autostart(self) -> None:
        if self._autostart_timer is not None:
            self._autostart_timer.cancel()
            self._autostart_timer = None
            try:
                self.start()
            except BagError as err:
                self.get_logger().error(f"cannot start recording: {err} (call ~/start to retry)")

    def _on_flush(self) -> None:
        with self._lock:
            writer = self._writer
            if writer is None:
                return
            try:
                writer.flush()
            except BagError as err:
                if writer.failure is not None:
                    self._stop_after_failure(writer, err)
                else:
                    self.get_logger().error(f"{err}", throttle_duration_sec=5.0)

    def _verdict(self) -> tuple[int, str]:
        """Level and message of the diagnostics (see the module docstring)."""
        if self._failure:
            return common.Diagnostics.ERROR, f"recording stopped: {self._failure}"
        if self.recording:
            return common.Diagnostics.OK, f"recording to {self.bag_path}"
        return common.Diagnostics.OK, "idle"

    def _on_parameters_set(self, params: Sequence[Any]) -> None:
        for p in params:
            if p.name == "flush_period_s":
                self._flush_timer.timer_period_ns = int(round(float(p.value) * 1e9))

    # -- shutdown ---------------------------------------------------------------------
    def close(self) -> None:
        """Finish the bag if one is open; refuse new ones.

        Safe to call twice, and while spinning.
        """
        if self._writer is not None:
            try:
                self.stop()
            except BagError as err:
                self.get_logger().error(f"{err}")
        self._closed = True


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros recorder``.

    SIGTERM (what ``ros2 launch`` and process managers send) ends the node like Ctrl-C;
    neither interrupts a callback, so the opening or finishing of a bag is never cut
    short (:func:`amscr_ros.nodes.common.run_node` only records the signal while the
    node spins, and then calls :meth:`RecorderNode.close`).
    """
    return common.run_node(RecorderNode, args)


__all__ = [
    "RECORDING_DEPTH",
    "RecorderConfigError",
    "RecorderNode",
    "SPECS",
    "main",
    "message_class",
    "recording_qos",
    "resolve_topics",
]

if __name__ == "__main__":
    raise SystemExit(main())
