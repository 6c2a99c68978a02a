"""Node ``sweep``: runs a scripted field-sweep experiment, marks its phases, and exits.

The plan is an :class:`amscr_ros.rig.experiment.Experiment` (config/experiments/*.yaml).
The node runs it once on the node clock and then ends its process with status 0:

1. waits ``start_delay_s`` (the graph connects);
2. calls ``/recorder/start`` (if ``record``) and ``/coil_driver/enable`` (if
   ``enable_driver``), waiting up to ``service_timeout_s`` for each service to appear; a
   missing or refusing service is a warning, and the sweep goes on;
3. publishes ``/experiment/events`` KIND_START, then ``/field/request`` at ``rate_hz``
   with :meth:`Experiment.field_at` of the time since the start, and KIND_PHASE when
   each segment (a step of a repeat) begins, with its name, step and repeat indices and
   target field. When a segment ends, its target is published once exactly (so every
   step's end field is requested, whatever the sampling), then the next samples;
4. at the end publishes the final field and KIND_END, keeps requesting that field for
   ``stop_delay_s`` so that the last messages reach the recorder, calls ``/recorder/stop``
   (only if it started the recording), logs a summary and shuts its context down.

Interrupted (Ctrl-C, SIGTERM, or :meth:`SweepNode.close` before the end) it publishes
KIND_ABORT and a zero-field request, and stops the recording it started.

Parameters (all read-only: a sweep is configured once)
------------------------------------------------------
Declared from :data:`SPECS` (see docs/parameters.md).
experiment (required): a name in config/experiments or a YAML path. rate_hz (100),
record (true), start_delay_s (1.0), enable_driver (true), service_timeout_s (5.0),
stop_delay_s (0.5).
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Any

import rclpy.signals
from amscr_msgs.msg import ExperimentEvent, FieldRequest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from amscr_ros.bags import topics
from amscr_ros.errors import InputError
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParamSpec
from amscr_ros.rig.experiment import Experiment, Segment, load_experiment

NODE_NAME = "sweep"
RECORDER_START = "/recorder/start"
RECORDER_STOP = "/recorder/stop"
DRIVER_ENABLE = "/coil_driver/enable"
ABORT_WAIT_S = 1.0


class SweepConfigError(InputError):
    """A sweep parameter is invalid; the message names it."""


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "experiment", "", "experiment: a name in config/experiments or a YAML path (required)"
    ),
    ParamSpec(
        "rate_hz",
        100.0,
        "field requests per second along the plan",
        unit="Hz",
        low=1.0,
        high=1000.0,
    ),
    ParamSpec("record", True, "start and stop the recorder"),
    ParamSpec("start_delay_s", 1.0, "wait before starting (graph)", unit="s", low=0.0, high=600.0),
    ParamSpec("enable_driver", True, f"call {DRIVER_ENABLE} at start"),
    ParamSpec(
        "service_timeout_s",
        5.0,
        "how long to wait for each service",
        unit="s",
        low=0.0,
        high=600.0,
    ),
    ParamSpec(
        "stop_delay_s",
        0.5,
        "hold after the end before stopping the recording",
        unit="s",
        low=0.0,
        high=60.0,
    ),
)
"""The node's parameters, all read-only (see docs/parameters.md)."""


@dataclass(frozen=True)
class SweepSummary:
    """What a finished (or aborted) sweep did."""

    experiment: str
    completed: bool
    planned_s: float
    elapsed_s: float
    requests: int
    phases: int
    recording: str  # the recorder's answer to stop, or why there is none

    def describe(self) -> str:
        state = "completed" if self.completed else "ABORTED"
        rate = self.requests / self.elapsed_s if self.elapsed_s > 0 else 0.0
        return (
            f"sweep {self.experiment!r} {state}: "
            f"{self.elapsed_s:.2f} s of {self.planned_s:.2f} s planned, "
            f"{self.phases} phases, {self.requests} field requests ({rate:.0f} Hz); "
            f"recording: {self.recording}"
        )


class _Call:
    """One service call in flight: wait for the service, call it, wait for the answer."""

    def __init__(self, client: Any, deadline_ns: int, on_result: Callable[[Any], None]) -> None:
        self.client = client
        self.name = client.srv_name
        self.deadline_ns = deadline_ns
        self.on_result = on_result
        self.future: Any = None

    def poll(self, now_ns: int, log: Any) -> bool:
        """Advance; True once finished (answered, absent or timed out)."""
        if self.future is None:
            if self.client.service_is_ready():
                self.future = self.client.call_async(Trigger.Request())
                return False
            if now_ns >= self.deadline_ns:
                log.warning(f"service {self.name} not available; going on without it")
                self.on_result(None)
                return True
            return False
        if self.future.done():
            self.on_result(self.future.result())
            return True
        if now_ns >= self.deadline_ns:
            log.warning(f"service {self.name} did not answer in time; going on without it")
            self.future.cancel()
            self.on_result(None)
            return True
        return False


class SweepNode(Node):
    """The ``sweep`` node (see the module docstring).

    Parameters
    ----------
    node_name : str
        Node name (default ``sweep``).
    on_finished : callable, optional
        Called with the node once the sweep is over (from the executor). Default: shut the
        node's context down, which ends ``rclpy.spin`` and so the process.
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).
    """

    def __init__(
        self,
        node_name: str = NODE_NAME,
        *,
        on_finished: Callable[[SweepNode], None] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(node_name, **kwargs)
        values = params.declare_parameters(self, SPECS, error=SweepConfigError)
        if not values["experiment"]:
            raise SweepConfigError(
                "parameter experiment is required (a name in config/experiments or a YAML path)"
            )
        self.experiment: Experiment = load_experiment(values["experiment"])
        self._rate_hz = values["rate_hz"]
        self._record = values["record"]
        self._start_delay_s = values["start_delay_s"]
        self._enable_driver = values["enable_driver"]
        self._service_timeout_s = values["service_timeout_s"]
        self._stop_delay_s = values["stop_delay_s"]

        self.segments: list[Segment] = self.experiment.segments()
        self._steps_per_repeat = len(self.experiment.steps)
        self._on_finished = on_finished if on_finished is not None else _shutdown_context
        self._lock = threading.Lock()  # close() may come from another thread than the executor's
        self._state = "delay"
        self._t_created_ns = self._now_ns()
        self._t0_ns = 0
        self._t_end_ns = 0
        self._next_segment = 0
        self._requests = 0
        self._last_field = (0.0, 0.0)
        self._calls: list[_Call] = []
        self._recording = False  # we started the recorder and have not stopped it
        self._recording_note = "not requested" if not self._record else "recorder not started"
        self.summary: SweepSummary | None = None
        self.finished = threading.Event()

        self._pub_request = self.create_publisher(
            FieldRequest, topics.FIELD_REQUEST, common.qos_for(topics.FIELD_REQUEST)
        )
        self._pub_event = self.create_publisher(
            ExperimentEvent, topics.EXPERIMENT_EVENTS, common.qos_for(topics.EXPERIMENT_EVENTS)
        )
        # clients now, so that the services are discovered during the start delay
        wanted = [RECORDER_START, RECORDER_STOP] if self._record else []
        wanted += [DRIVER_ENABLE] if self._enable_driver else []
        self._clients_by_name = {name: self.create_client(Trigger, name) for name in wanted}
        self._timer = self.create_timer(1.0 / self._rate_hz, self._on_tick)
        self.get_logger().info(
            f"sweep {self.experiment.name!r}: {len(self.segments)} phases, "
            f"{self.experiment.duration_s:.2f} s, "
            f"{self._rate_hz:g} Hz; starting in {self._start_delay_s:g} s"
        )

    # -- time -------------------------------------------------------------------------
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    @property
    def state(self) -> str:
        """delay, prepare, run, linger, stopping, done or aborted."""
        return self._state

    # -- the state machine, one step per tick -----------------------------------------
    def _on_tick(self) -> None:
        with self._lock:
            if self._state in ("done", "aborted"):
                return
            now = self._now_ns()
            if self._state == "delay":
                if now - self._t_created_ns >= self._start_delay_s * 1e9:
                    self._prepare(now)
            if self._state == "prepare":
                self._calls = [c for c in self._calls if not c.poll(now, self.get_logger())]
                if not self._calls:
                    self._begin(now)
            if self._state == "run":
                self._run(now)
            if self._state == "linger":
                if now >= self._t_end_ns + self._stop_delay_s * 1e9:
                    self._state = "stopping"
                    if self._recording:
                        self._calls = [
                            _Call(
                                self._clients_by_name[RECORDER_STOP],
                                now + self._timeout_ns(),
                                self._on_recorder_stopped,
                            )
                        ]
                elif now > self._t_end_ns:
                    self._request(
                        *self._last_field
                    )  # hold the final field (the driver's watchdog)
            if self._state == "stopping":
                self._calls = [c for c in self._calls if not c.poll(now, self.get_logger())]
                if not self._calls:
                    self._finish(completed=True)
        if self._state == "done":
            self._timer.cancel()
            self._on_finished(self)

    def _timeout_ns(self) -> int:
        return int(self._service_timeout_s * 1e9)

    def _prepare(self, now: int) -> None:
        self._state = "prepare"
        deadline = now + self._timeout_ns()
        if self._record:
            self._calls.append(
                _Call(self._clients_by_name[RECORDER_START], deadline, self._on_recorder_started)
            )
        if self._enable_driver:
            self._calls.append(
                _Call(self._clients_by_name[DRIVER_ENABLE], deadline, self._on_driver_enabled)
            )

    def _on_recorder_started(self, response: Any) -> None:
        if response is None:
            self._recording_note = "no recorder"
        elif response.success:
            self._recording = True
            self._recording_note = response.message
            self.get_logger().info(f"recorder: {response.message}")
        else:
            self._recording_note = f"recorder refused to start: {response.message}"
            self.get_logger().warning(self._recording_note)

    def _on_recorder_stopped(self, response: Any) -> None:
        self._recording = False
        if response is None:
            self._recording_note = "recorder did not confirm the stop"
        else:
            self._recording_note = response.message
            if not response.success:
                self.get_logger().warning(f"recorder refused to stop: {response.message}")

    def _on_driver_enabled(self, response: Any) -> None:
        if response is not None:
            (self.get_logger().info if response.success else self.get_logger().warning)(
                f"coil driver: {response.message}"
            )

    def _begin(self, now: int) -> None:
        self._state = "run"
        self._t0_ns = now
        first = self.segments[0]
        self._event(
            ExperimentEvent.KIND_START,
            "start",
            first,
            detail=(
                f"{len(self.segments)} phases, {self.experiment.duration_s:.3f} s planned, "
                f"{self._rate_hz:g} Hz"
            ),
        )

    def _run(self, now: int) -> None:
        duration = self.experiment.duration_s
        t = (now - self._t0_ns) * 1e-9
        final = t >= duration
        magnitude, direction, seg = self.experiment.field_at(min(t, duration))
        k = seg.repeat_index * self._steps_per_repeat + seg.step_index
        while self._next_segment <= k:
            if self._next_segment > 0:  # the segment before ended: request its target exactly
                self._request(*self.segments[self._next_segment - 1].end)
            nxt = self.segments[self._next_segment]
            self._event(ExperimentEvent.KIND_PHASE, nxt.phase, nxt, detail=_describe_segment(nxt))
            self._next_segment += 1
        self._request(magnitude, direction)
        if final:
            self._t_end_ns = now
            self._event(
                ExperimentEvent.KIND_END,
                "end",
                self.segments[-1],
                detail=f"{self._requests} field requests in {t:.3f} s",
            )
            self._state = "linger"

    def _finish(self, *, completed: bool) -> None:
        elapsed = ((self._t_end_ns or self._now_ns()) - self._t0_ns) * 1e-9 if self._t0_ns else 0.0
        self.summary = SweepSummary(
            self.experiment.name,
            completed,
            self.experiment.duration_s,
            elapsed,
            self._requests,
            self._next_segment,
            self._recording_note,
        )
        self._state = "done" if completed else "aborted"
        (self.get_logger().info if completed else self.get_logger().warning)(
            self.summary.describe()
        )
        self.finished.set()

    # -- publishing -------------------------------------------------------------------
    def _request(self, magnitude: float, direction: float) -> None:
        msg = convert.field_request(magnitude, direction, self.get_clock().now().to_msg())
        if common.publish(self, self._pub_request, msg):
            self._requests += 1
            self._last_field = (float(magnitude), float(direction))

    def _event(
        self,
        kind: int,
        phase: str,
        seg: Segment,
        *,
        detail: str = "",
        target: tuple[float, float] | None = None,
    ) -> None:
        msg = ExperimentEvent()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = "rig"
        msg.kind = int(kind)
        msg.experiment = self.experiment.name
        msg.phase = phase
        msg.step_index = int(seg.step_index)
        msg.repeat_index = int(seg.repeat_index)
        msg.target_magnitude_a_per_m, msg.target_direction_rad = (
            float(v) for v in (target or seg.end)
        )
        msg.detail = detail
        common.publish(self, self._pub_event, msg)

    # -- shutdown ---------------------------------------------------------------------
    def close(self) -> None:
        """Abort a sweep that has not finished.

        Publishes KIND_ABORT and a zero field, and stops the recording it started. Safe to
        call twice and after the end (then it does nothing).
        """
        with self._lock:
            if self._state in ("done", "aborted"):
                return
            t = (self._now_ns() - self._t0_ns) * 1e-9 if self._t0_ns else 0.0
            seg = self.segments[max(self._next_segment - 1, 0)]
            self._event(
                ExperimentEvent.KIND_ABORT,
                "abort",
                seg,
                target=(0.0, self._last_field[1]),
                detail=f"interrupted in state {self._state} at t = {t:.3f} s; field off",
            )
            if self._state != "delay":
                self._request(0.0, self._last_field[1])
            self._t_end_ns = self._now_ns()
            future = None
            if self._recording and self.context.ok():
                client = self._clients_by_name[RECORDER_STOP]
                if client.service_is_ready():
                    future = client.call_async(Trigger.Request())
            self._finish(completed=False)
        if future is not None:
            self._wait(future)
            self._on_recorder_stopped(future.result() if future.done() else None)
            self.get_logger().warning(f"recording: {self._recording_note}")

    def _wait(self, future: Any) -> None:
        """Wait up to ABORT_WAIT_S for a service answer, spinning the node if nobody else does."""
        if self.executor is None and self.context.ok():
            executor = SingleThreadedExecutor(context=self.context)
            try:
                executor.add_node(self)
                executor.spin_until_future_complete(future, timeout_sec=ABORT_WAIT_S)
            except Exception:  # noqa: BLE001 - shutting down: best effort
                pass
            finally:
                executor.remove_node(self)
                executor.shutdown(timeout_sec=0.0)
            return
        deadline = time.monotonic() + ABORT_WAIT_S
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.005)


def _describe_segment(seg: Segment) -> str:
    (m0, d0), (m1, d1) = seg.start, seg.end
    how = "set" if seg.duration_s == 0 else f"ramp over {seg.duration_s:.3f} s"
    return (
        f"{how}: {m0:g} A/m, {math.degrees(d0):.2f} deg -> "
        f"{m1:g} A/m, {math.degrees(d1):.2f} deg; "
        f"hold {seg.dwell_s:.3f} s"
    )


def _shutdown_context(node: SweepNode) -> None:
    node.context.try_shutdown()


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def sweep() -> SweepNode:
    """The node of ``main``, with signal handlers that let it abort cleanly."""
    # rclpy's handlers shut the context down on SIGINT/SIGTERM before any of our code runs,
    # and then KIND_ABORT cannot be published. Plain Python handlers instead: the signal
    # raises KeyboardInterrupt in spin (the tick timer wakes the executor at rate_hz),
    # run_node calls close() with the context still valid, and close() aborts cleanly.
    rclpy.signals.uninstall_signal_handlers()
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    return SweepNode()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros sweep``.

    Runs the experiment once, returns 0 when done.
    """
    return common.run_node(sweep, args)


__all__ = ["SPECS", "SweepConfigError", "SweepNode", "SweepSummary", "main"]

if __name__ == "__main__":
    raise SystemExit(main())
