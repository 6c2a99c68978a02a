"""Node ``recorder``: the graph's topics, serialized as they arrive, into a rosbag2 MCAP bag.

Every topic of ``topics`` is subscribed with ``raw=True`` and its QoS from
:mod:`amscr_ros.bags.topics` (sensor data, best effort, for the camera; reliable for the
rest); each message's CDR bytes go straight into
:meth:`amscr_ros.bags.writer.BagWriter.write_serialized` with the receive time on the
node clock. Nothing is ever deserialized. The bag is the rosbag2 layout Jazzy writes (a
folder with ``metadata.yaml`` and ``<name>.mcap``, schemas embedded, the offered QoS of
each topic), so ``ros2 bag info``, Foxglove, rosbags and the mcap tools read it.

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
the open chunk is written to disk that often, and a bag that was never finished is read
back with ``open_bag(path, allow_partial=True)``. The bag is finished on ``~/stop``, on
:meth:`RecorderNode.close` (called by :func:`amscr_ros.nodes.common.run_node` at
shutdown) and so on Ctrl-C and on SIGTERM (``main`` turns SIGTERM into the same path).

Services (std_srvs/Trigger)
---------------------------
``~/start``: open a new bag (refused while recording); ``~/stop``: finish it (refused
when not recording). ``message`` names the bag (and the counts, for stop).

Topics
------
Subscribes the ``topics``; publishes ``/diagnostics`` (diagnostic_msgs/DiagnosticArray)
at 1 Hz: recording or idle, the bag, messages per topic.

Parameters
----------
Declared from :data:`SPECS` (see docs/parameters.md).
topics (read-only, string array; default all of DEFAULT_TOPICS), autostart (read-only,
true); output_dir ("bags/"), bag_name (""), compression ("none" or "zstd") and
flush_period_s (1.0 s) may change at run time and apply to the next bag (flush_period_s
at once).
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_srvs.srv import Trigger

from amscr_ros.bags import BagError, BagWriteError, BagWriter
from amscr_ros.bags import topics as topic_table
from amscr_ros.bags.topics import DEFAULT_TOPICS, TopicSpec
from amscr_ros.errors import InputError
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParamSpec

NODE_NAME = "recorder"
COMPRESSIONS = ("none", "zstd")
DIAGNOSTICS_PERIOD_S = 1.0
BAG_PREFIX = "amscr_"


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
        clock = self.get_clock()
        for spec in (
            self.specs
        ):  # (the node keeps its entities; rclpy's Node owns _subscriptions, _services)
            self.create_subscription(
                message_class(spec.msgtype),
                spec.name,
                self._writer_callback(spec.name, clock),
                common.qos_for(spec.name),
                raw=True,
            )
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self._pub_diag = self.create_publisher(
            DiagnosticArray, topic_table.DIAGNOSTICS, common.qos_for(topic_table.DIAGNOSTICS)
        )
        self._flush_timer = self.create_timer(flush, self._on_flush)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics)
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
        """Messages written per topic to the open bag, else to the last one."""
        writer = self._writer
        return writer.stats() if writer is not None else dict(self._last_counts)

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
            with INTERRUPTS.held():  # a signal now would lose the writer before it is stored
                self._writer = BagWriter(
                    path,
                    topics=self.specs,
                    compression=None if compression == "none" else compression,
                    custom_data={"recorded_by": f"amscr_ros {self.get_fully_qualified_name()}"},
                )
            self._started_ns = self.get_clock().now().nanoseconds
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
                raise BagError("not recording")
            self._writer = None
            duration_s = (self.get_clock().now().nanoseconds - self._started_ns) * 1e-9
            counts = writer.stats()
            self._last_bag, self._last_counts = writer.path, counts
            with INTERRUPTS.held():  # a half-written summary would make the bag unreadable
                writer.finish()
        per_topic = ", ".join(f"{name}: {n}" for name, n in counts.items())
        self.get_logger().info(
            f"bag {writer.path} finished: {sum(counts.values())} messages "
            f"in {duration_s:.1f} s ({per_topic})"
        )
        return writer.path, counts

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

        def write(data: bytes) -> None:
            t_ns = clock.now().nanoseconds
            with lock:
                writer = self._writer
                if writer is not None:
                    try:
                        writer.write_serialized(topic, t_ns, data)
                    except BagError as err:
                        self.get_logger().error(f"{err}", throttle_duration_sec=1.0)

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
                self.get_logger().error(f"{err}", throttle_duration_sec=5.0)

    def _on_diagnostics(self) -> None:
        if self._closed or not self.context.ok():
            return
        st = DiagnosticStatus(name=f"{self.get_name()}: recording", hardware_id="")
        path, counts = self.bag_path, self.counts()
        st.level = DiagnosticStatus.OK
        st.message = f"recording to {path}" if self.recording else "idle"
        st.values = [
            KeyValue(key="bag", value=str(path or "")),
            KeyValue(key="messages", value=str(sum(counts.values()))),
        ]
        st.values += [KeyValue(key=name, value=str(n)) for name, n in counts.items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        common.publish(self, self._pub_diag, msg)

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


class DeferredInterrupt:
    """SIGINT / SIGTERM -> KeyboardInterrupt, held back while a bag is being opened or finished.

    ``main`` installs :meth:`handler` for both signals before rclpy does (rclpy's own
    handler shuts the context down and then chains to it). The interrupt then ends
    ``spin`` and :func:`amscr_ros.nodes.common.run_node` calls :meth:`RecorderNode.close`,
    which finishes the bag; inside :meth:`held` it is raised at the end of the block.
    Outside ``main`` (tests, composition) no handler is installed and :meth:`held` costs
    a counter.
    """

    def __init__(self) -> None:
        self._depth = 0
        self._pending = False

    def handler(self, signum: int, frame: FrameType | None) -> None:
        if self._depth:
            self._pending = True
            return
        raise KeyboardInterrupt

    @contextmanager
    def held(self) -> Iterator[None]:
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            if not self._depth and self._pending:
                self._pending = False
                raise KeyboardInterrupt


INTERRUPTS = DeferredInterrupt()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros recorder``.

    SIGTERM (what ``ros2 launch`` and process managers send) ends the node like Ctrl-C,
    and neither interrupts the opening or finishing of a bag (:class:`DeferredInterrupt`).
    """
    signal.signal(signal.SIGINT, INTERRUPTS.handler)
    signal.signal(signal.SIGTERM, INTERRUPTS.handler)
    return common.run_node(RecorderNode, args)


__all__ = [
    "DeferredInterrupt",
    "INTERRUPTS",
    "RecorderConfigError",
    "RecorderNode",
    "SPECS",
    "main",
    "message_class",
    "resolve_topics",
]

if __name__ == "__main__":
    raise SystemExit(main())
