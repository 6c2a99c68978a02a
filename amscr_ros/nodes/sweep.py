"""Node ``sweep``: runs a scripted field-sweep experiment, marks its phases, and exits.

The plan is an :class:`amscr_ros.rig.experiment.Experiment` (config/experiments/*.yaml).
The node runs it once on the node clock (wall time, or the simulated rig's ``/clock``
with ``use_sim_time``) and then ends its process:

1. waits ``start_delay_s`` from its first tick with a valid clock;
2. **connect**: waits up to ``service_timeout_s`` for the graph: a subscriber of
   ``field/request`` (the coil driver), the driver's first ``coils/currents`` (when
   ``driver_timeout_s`` > 0) and, when ``record``, the recorder's ``recorder/start``;
   whatever is still missing then is a failure, named: requests into the void, or an
   experiment nobody records, are no experiment;
3. **driver** (if ``require_active_driver``): asks ``coil_driver/get_state`` (the
   managed coil driver's lifecycle service) and refuses to start unless the driver is
   *active*; an absent service or another state is a failure;
4. **prepare** (if ``record``): calls ``recorder/start``; a recorder that does not answer
   or refuses is a failure;
5. **run**: publishes ``experiment/events`` KIND_START, then ``field/request`` at
   ``rate_hz`` with :meth:`Experiment.field_at` of the time since the start, and
   KIND_PHASE when each segment (a step of a repeat) begins, with its name, step and
   repeat indices and target field. When a segment ends, its target is published once
   exactly (so every step's end field is requested, whatever the sampling), then the
   next samples;
6. at the end publishes the final field and KIND_END, keeps requesting that field for
   ``stop_delay_s`` so that the last messages reach the recorder, calls
   ``recorder/stop`` (only if it started the recording), logs a summary and shuts its
   context down.

While it runs (connect to linger) it watches ``coils/currents``: with
``driver_timeout_s`` > 0, no message for that long (a dead or hung driver), or a driver
that reports itself disabled or in emergency stop, aborts the sweep with a failure.

An abort (Ctrl-C or SIGTERM, :meth:`SweepNode.close`, or a failure) publishes KIND_ABORT
and a zero-field request, and stops the recording it started, waiting up to
``ABORT_WAIT_S`` for the recorder's answer while the node keeps spinning.

Exit status of the process: 0 when the plan completed or was interrupted on purpose
(Ctrl-C, SIGTERM); 1 on a failure (no subscriber, driver not active, driver lost), with
one line on stderr naming it; 2 on invalid parameters.

All names are relative (``field/request``, ``coil_driver/get_state``, ``recorder/start``),
so ``--ros-args -r __ns:=/rig2`` moves the sweep with its rig.

Parameters (all read-only: a sweep is configured once)
------------------------------------------------------
Declared from :data:`SPECS` (see docs/parameters.md).
experiment (required): a name in config/experiments or a YAML path. rate_hz (100),
record (true), start_delay_s (1.0), require_active_driver (true), driver_timeout_s
(0.5; 0 = do not watch), service_timeout_s (30.0), stop_delay_s (0.5).
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from amscr_msgs.msg import CoilCurrents, ExperimentEvent, FieldRequest
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from amscr_ros.bags import topics
from amscr_ros.errors import InputError
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParamSpec, config_check
from amscr_ros.rig.experiment import Experiment, Segment, load_experiment

NODE_NAME = "sweep"
RECORDER_START = "recorder/start"
RECORDER_STOP = "recorder/stop"
DRIVER_GET_STATE = "coil_driver/get_state"
ABORT_WAIT_S = 1.0
"""How long an abort waits for the recorder to confirm the stop, s."""
FLUSH_TIMEOUT_S = 1.0
"""How long the end of a sweep waits for its last messages to be acknowledged, s."""
EXIT_FAILURE = 1

LIFECYCLE_LABELS = {
    State.PRIMARY_STATE_UNKNOWN: "unknown",
    State.PRIMARY_STATE_UNCONFIGURED: "unconfigured",
    State.PRIMARY_STATE_INACTIVE: "inactive",
    State.PRIMARY_STATE_ACTIVE: "active",
    State.PRIMARY_STATE_FINALIZED: "finalized",
}
DRIVER_STATES = {
    CoilCurrents.STATE_DISABLED: "disabled",
    CoilCurrents.STATE_ENABLED: "enabled",
    CoilCurrents.STATE_ESTOP: "emergency stop",
}
WATCHED_STATES = ("connect", "driver", "prepare", "run", "linger")
"""States in which a silent or disabled coil driver aborts the sweep."""
TERMINAL_STATES = ("done", "aborted")


class SweepConfigError(InputError):
    """A sweep parameter is invalid; the message names it."""


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "experiment",
        "",
        "experiment: a name in config/experiments or a YAML path (required)",
        check=config_check("experiments", "experiment"),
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
    ParamSpec(
        "require_active_driver",
        True,
        f"refuse to start unless {DRIVER_GET_STATE} says active",
    ),
    ParamSpec(
        "driver_timeout_s",
        0.5,
        "abort when no coils/currents arrive for this long (0 = do not watch)",
        unit="s",
        low=0.0,
        high=60.0,
    ),
    ParamSpec(
        "service_timeout_s",
        30.0,
        "how long to wait for the graph (driver, recorder) and each service",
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
    """What a finished (or aborted) sweep did.

    ``failure`` is the reason of a failed sweep (exit status 1), "" otherwise.
    """

    experiment: str
    completed: bool
    planned_s: float
    elapsed_s: float
    requests: int
    phases: int
    recording: str  # the recorder's answer to stop, or why there is none
    failure: str = ""

    def describe(self) -> str:
        state = "completed" if self.completed else ("FAILED" if self.failure else "ABORTED")
        rate = self.requests / self.elapsed_s if self.elapsed_s > 0 else 0.0
        reason = f" ({self.failure})" if self.failure else ""
        return (
            f"sweep {self.experiment!r} {state}{reason}: "
            f"{self.elapsed_s:.2f} s of {self.planned_s:.2f} s planned, "
            f"{self.phases} phases, {self.requests} field requests ({rate:.0f} Hz); "
            f"recording: {self.recording}"
        )


class _Call:
    """One service call in flight: wait for the service, call it, wait for the answer.

    ``on_result`` gets the response, or None when the service did not appear or answer
    before ``deadline_ns`` (node clock); ``quiet`` leaves the warning to the caller.
    """

    def __init__(
        self,
        client: Any,
        request: Any,
        deadline_ns: int,
        on_result: Callable[[Any], None],
        *,
        quiet: bool = False,
    ) -> None:
        self.client = client
        self.request = request
        self.name = client.srv_name
        self.deadline_ns = deadline_ns
        self.on_result = on_result
        self.quiet = quiet
        self.future: Any = None

    def poll(self, now_ns: int, log: Any) -> bool:
        """Advance; True once finished (answered, absent or timed out)."""
        if self.future is None:
            if self.client.service_is_ready():
                self.future = self.client.call_async(self.request)
                return False
            if now_ns >= self.deadline_ns:
                if not self.quiet:
                    log.warning(f"service {self.name} not available; going on without it")
                self.on_result(None)
                return True
            return False
        if self.future.done():
            self.on_result(self.future.result())
            return True
        if now_ns >= self.deadline_ns:
            if not self.quiet:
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
        self._require_active = values["require_active_driver"]
        self._driver_timeout_s = values["driver_timeout_s"]
        self._service_timeout_s = values["service_timeout_s"]
        self._stop_delay_s = values["stop_delay_s"]

        self.segments: list[Segment] = self.experiment.segments()
        self._steps_per_repeat = len(self.experiment.steps)
        self._on_finished = on_finished if on_finished is not None else _shutdown_context
        # the executor's callbacks and close() (another thread) share the state machine
        self._lock = threading.RLock()
        self._state = "delay"
        self._t_first_ns = 0  # first tick with a valid clock
        self._t_phase_ns = 0  # when the current waiting state began
        self._t0_ns = 0
        self._t_end_ns = 0
        self._next_segment = 0
        self._requests = 0
        self._last_field = (0.0, 0.0)
        self._calls: list[_Call] = []
        self._recording = False  # we started the recorder and have not stopped it
        self._recording_note = "not requested" if not self._record else "recorder not started"
        self._driver_last_ns: int | None = None  # node clock of the last coils/currents
        self._driver_state: int | None = None
        self._abort_reason: str | None = None  # set: abort at the next tick
        self._abort_failure = ""
        self._tick_thread: int | None = None
        self._tick_wall = 0.0
        self._last_tick_ns = 0
        self.summary: SweepSummary | None = None
        self.finished = threading.Event()
        self._diag = common.Diagnostics(self, name="experiment")
        # the request rate is judged only while the plan runs
        self._requests_rate = self._diag.rate(
            "requests", self._rate_hz, expected=lambda: self._state == "run"
        )
        self._diag.value("experiment", lambda: self.experiment.name)
        self._diag.value("state", lambda: self._state)
        self._diag.value("phases done", lambda: self._next_segment)
        self._diag.value("phases", lambda: len(self.segments))
        self._diag.value("requests", lambda: self._requests)
        self._diag.value("recording", lambda: self._recording_note)
        self._diag.check(self._verdict)

        self._pub_request = self.create_publisher(
            FieldRequest, topics.FIELD_REQUEST, common.publisher_qos(topics.FIELD_REQUEST)
        )
        self._pub_event = self.create_publisher(
            ExperimentEvent,
            topics.EXPERIMENT_EVENTS,
            common.publisher_qos(topics.EXPERIMENT_EVENTS),
        )
        self._sub_currents = self.create_subscription(
            CoilCurrents,
            topics.COIL_CURRENTS,
            self._on_currents,
            common.subscription_qos(topics.COIL_CURRENTS),
        )
        # clients now, so that the services are discovered during the start delay
        self._recorder_start = self.create_client(Trigger, RECORDER_START)
        self._recorder_stop = self.create_client(Trigger, RECORDER_STOP)
        self._driver_state_client = self.create_client(GetState, DRIVER_GET_STATE)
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
        """delay, connect, driver, prepare, run, linger, stopping, aborting, done or aborted."""
        return self._state

    @property
    def failure(self) -> str:
        """Why the sweep failed (exit status 1), or "" (completed, interrupted, running)."""
        return self.summary.failure if self.summary is not None else ""

    # -- inputs -----------------------------------------------------------------------
    def _on_currents(self, msg: CoilCurrents) -> None:
        with self._lock:
            self._driver_last_ns = self._now_ns()
            self._driver_state = int(msg.state)

    def request_abort(self, reason: str, *, failure: str = "") -> None:
        """Abort at the next tick (thread- and signal-safe: it only sets a field).

        ``failure`` non-empty makes it a failed sweep (exit status 1) with that reason.
        """
        if self._abort_reason is None:
            self._abort_failure = failure
            self._abort_reason = reason

    # -- the state machine, one step per tick -----------------------------------------
    def _on_tick(self) -> None:
        self._tick_thread = threading.get_ident()
        self._tick_wall = time.monotonic()
        with self._lock:
            if self._state in TERMINAL_STATES:
                return
            now = self._now_ns()
            if now <= 0:
                return  # sim time before the first /clock message
            if self._t_first_ns == 0:
                self._t_first_ns = now
            # a tick that comes late saw this process starved: the currents queued meanwhile
            # have not been handled yet, so the driver is judged at the next tick only
            if now - self._last_tick_ns < 0.5 * self._driver_timeout_s * 1e9:
                self._watch_driver(now)
            self._last_tick_ns = now
            if self._abort_reason is not None and self._state != "aborting":
                self._begin_abort(now)
            if self._state == "delay":
                if now - self._t_first_ns >= self._start_delay_s * 1e9:
                    self._enter("connect", now)
            if self._state == "connect":
                self._connect(now)
            if self._state == "driver":
                self._calls = [c for c in self._calls if not c.poll(now, self.get_logger())]
                if not self._calls and self._state == "driver":
                    self._prepare(now)
            if self._state == "prepare":
                self._calls = [c for c in self._calls if not c.poll(now, self.get_logger())]
                if not self._calls and self._abort_reason is None:
                    self._begin(now)
            if self._state == "run":
                self._run(now)
            if self._state == "linger":
                if now >= self._t_end_ns + self._stop_delay_s * 1e9:
                    self._state = "stopping"
                    if self._recording:
                        self._calls = [self._stop_call(now + self._timeout_ns())]
                elif now > self._t_end_ns:
                    self._request(*self._last_field)  # hold the final field (the watchdog)
            if self._state in ("stopping", "aborting"):
                self._calls = [c for c in self._calls if not c.poll(now, self.get_logger())]
                if not self._calls:
                    if self._state == "stopping":
                        self._finish(completed=True)
                    else:
                        self._finish(completed=False, failure=self._abort_failure)
            finished = self._state in TERMINAL_STATES
        if finished:
            self._timer.cancel()
            self._on_finished(self)

    def _enter(self, state: str, now: int) -> None:
        self._state = state
        self._t_phase_ns = now

    def _timeout_ns(self) -> int:
        return int(self._service_timeout_s * 1e9)

    def _fail(self, reason: str) -> None:
        """A failure before or during the run: one error line, then the abort path."""
        self.get_logger().error(reason)
        self.request_abort(reason, failure=reason)

    def _watch_driver(self, now: int) -> None:
        if self._state not in WATCHED_STATES or self._abort_reason is not None:
            return
        if self._driver_timeout_s <= 0.0 or self._driver_last_ns is None:
            return  # not watched, or still connecting (the connect time-out rules)
        silent_s = (now - self._driver_last_ns) * 1e-9
        if silent_s > self._driver_timeout_s:
            self._fail(
                f"coil driver lost: no {self._sub_currents.topic_name} for {silent_s:.2f} s "
                f"(driver_timeout_s {self._driver_timeout_s:g}); aborting"
            )
        elif self._state in ("run", "linger") and self._driver_state != CoilCurrents.STATE_ENABLED:
            label = DRIVER_STATES.get(self._driver_state or 0, str(self._driver_state))
            self._fail(f"coil driver is {label} during the sweep; aborting")

    def _missing(self) -> list[str]:
        """What the sweep still waits for before it may start (connect state)."""
        missing = []
        if self._pub_request.get_subscription_count() < 1:
            missing.append(f"no subscriber of {self._pub_request.topic_name}")
        if self._driver_timeout_s > 0.0 and self._driver_last_ns is None:
            missing.append(f"no {self._sub_currents.topic_name} from the coil driver")
        if self._record and not self._recorder_start.service_is_ready():
            missing.append(f"no recorder ({self._recorder_start.srv_name})")
        return missing

    def _connect(self, now: int) -> None:
        missing = self._missing()
        if not missing:
            if self._require_active:
                self._enter("driver", now)
                self._calls = [
                    _Call(
                        self._driver_state_client,
                        GetState.Request(),
                        now + self._timeout_ns(),
                        self._on_driver_state,
                        quiet=True,
                    )
                ]
            else:
                self._prepare(now)
        elif now - self._t_phase_ns >= self._timeout_ns():
            who = "are the coil driver and the recorder" if self._record else "is the coil driver"
            self._fail(
                f"the graph is not there after {self._service_timeout_s:g} s: "
                f"{'; '.join(missing)} ({who} running in this namespace?)"
            )

    def _on_driver_state(self, response: Any) -> None:
        if response is None:
            self._fail(
                f"coil driver not found: {self._driver_state_client.srv_name} did not answer "
                f"within {self._service_timeout_s:g} s (is coil_driver running in this "
                "namespace?)"
            )
            return
        state = response.current_state
        if state.id != State.PRIMARY_STATE_ACTIVE:
            label = state.label or LIFECYCLE_LABELS.get(state.id, str(state.id))
            self._fail(
                f"coil driver is {label}, not active: refusing to start "
                "(activate it: ros2 lifecycle set coil_driver activate)"
            )
        else:
            self.get_logger().info("coil driver is active")

    def _prepare(self, now: int) -> None:
        self._enter("prepare", now)
        if self._record:
            self._calls = [
                _Call(
                    self._recorder_start,
                    Trigger.Request(),
                    now + self._timeout_ns(),
                    self._on_recorder_started,
                )
            ]

    def _stop_call(self, deadline_ns: int) -> _Call:
        return _Call(
            self._recorder_stop, Trigger.Request(), deadline_ns, self._on_recorder_stopped
        )

    def _on_recorder_started(self, response: Any) -> None:
        if response is None:
            self._recording_note = "no recorder"
            self._fail(
                f"the recorder did not answer {self._recorder_start.srv_name} within "
                f"{self._service_timeout_s:g} s: refusing to run an experiment that is not "
                "recorded (record:=false runs without)"
            )
        elif response.success:
            self._recording = True
            self._recording_note = response.message
            self.get_logger().info(f"recorder: {response.message}")
        else:
            self._recording_note = f"recorder refused to start: {response.message}"
            self._fail(f"{self._recording_note}: refusing to run unrecorded")

    def _on_recorder_stopped(self, response: Any) -> None:
        self._recording = False
        if response is None:
            self._recording_note = "recorder did not confirm the stop"
        else:
            self._recording_note = response.message
            if not response.success:
                self.get_logger().warning(f"recorder refused to stop: {response.message}")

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

    def _begin_abort(self, now: int) -> None:
        """Publish ABORT and a zero field, then wait (ticking) for the recorder's stop."""
        started = self._state not in ("delay", "connect", "driver")
        t = (now - self._t0_ns) * 1e-9 if self._t0_ns else 0.0
        seg = self.segments[max(self._next_segment - 1, 0)]
        self._event(
            ExperimentEvent.KIND_ABORT,
            "abort",
            seg,
            target=(0.0, self._last_field[1]),
            detail=f"{self._abort_reason}; in state {self._state} at t = {t:.3f} s; field off",
        )
        if started or self._requests:
            self._request(0.0, self._last_field[1])
        self._t_end_ns = now
        self._calls = [c for c in self._calls if c.future is not None and not c.future.done()]
        for call in self._calls:
            call.future.cancel()
        self._calls = []
        if self._recording:
            self._calls = [self._stop_call(now + int(ABORT_WAIT_S * 1e9))]
        self._state = "aborting"

    def _finish(self, *, completed: bool, failure: str = "") -> None:
        elapsed = ((self._t_end_ns or self._now_ns()) - self._t0_ns) * 1e-9 if self._t0_ns else 0.0
        self.summary = SweepSummary(
            self.experiment.name,
            completed,
            self.experiment.duration_s,
            elapsed,
            self._requests,
            self._next_segment,
            self._recording_note,
            failure,
        )
        self._state = "done" if completed else "aborted"
        (self.get_logger().info if completed else self.get_logger().warning)(
            self.summary.describe()
        )
        self.finished.set()

    # -- publishing -------------------------------------------------------------------
    def _verdict(self) -> tuple[int, str] | None:
        """The diagnostics' judgement: ERROR on a failure, WARN while aborting."""
        if self.failure:
            return common.Diagnostics.ERROR, f"failed: {self.failure}"
        if self._state in ("aborting", "aborted"):
            return common.Diagnostics.WARN, f"aborted: {self._abort_reason or 'interrupted'}"
        return None

    def _request(self, magnitude: float, direction: float) -> None:
        msg = convert.field_request(magnitude, direction, self.get_clock().now().to_msg())
        if common.publish(self, self._pub_request, msg):
            self._requests_rate.tick()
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
        """Abort a sweep that has not finished, and wait for the abort to complete.

        Publishes KIND_ABORT and a zero field, and stops the recording it started
        (waiting up to ``ABORT_WAIT_S`` for the recorder). When an executor is spinning
        this node in another thread, the abort runs there and this call waits for it;
        otherwise (after ``spin`` ended, or never spun) the node is spun here until the
        abort is done. Safe to call twice and after the end (then it does nothing).
        """
        if self._state in TERMINAL_STATES:
            return
        from amscr_ros.nodes.entry import STOP

        by = f" by {signal.Signals(STOP.requested).name}" if STOP.requested else ""
        self.request_abort(f"interrupted{by}")
        spun_elsewhere = (
            self._tick_thread is not None
            and self._tick_thread != threading.get_ident()
            and time.monotonic() - self._tick_wall < max(0.5, 3.0 / self._rate_hz)
        )
        deadline = time.monotonic() + ABORT_WAIT_S + 1.0
        if spun_elsewhere:
            while not self.finished.is_set() and time.monotonic() < deadline:
                time.sleep(0.005)
        elif self.context.ok():
            on_finished, self._on_finished = self._on_finished, lambda node: None
            old = self.executor
            if old is not None:
                old.remove_node(self)
            executor = SingleThreadedExecutor(context=self.context)
            try:
                executor.add_node(self)
                while not self.finished.is_set() and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.02)
            except Exception:  # noqa: BLE001 - shutting down: best effort
                pass
            finally:
                executor.remove_node(self)
                executor.shutdown(timeout_sec=0.0)
                self._on_finished = on_finished
        if not self.finished.is_set():
            with self._lock:  # nothing spun: finish the books without the recorder
                if self._state not in TERMINAL_STATES:
                    if self._state != "aborting":
                        self._begin_abort(self._now_ns())
                    if self._recording:
                        self._recording_note = "recorder did not confirm the stop"
                    self._finish(completed=False, failure=self._abort_failure)
        if self._recording_note and self.summary is not None and not self.summary.completed:
            self.get_logger().warning(f"recording: {self._recording_note}")
        self.flush()

    def flush(self, timeout_s: float = FLUSH_TIMEOUT_S) -> None:
        """Wait until the subscribers have the last events and field requests.

        The process may end right after the sweep does, and a reliable message still in
        the writer's queue would then be lost (the ABORT event and the zero field went
        missing under load). Best effort, at most ``timeout_s`` per publisher.
        """
        common.flush_publishers(self, (self._pub_event, self._pub_request), timeout_s)


def _describe_segment(seg: Segment) -> str:
    (m0, d0), (m1, d1) = seg.start, seg.end
    how = "set" if seg.duration_s == 0 else f"ramp over {seg.duration_s:.3f} s"
    return (
        f"{how}: {m0:g} A/m, {math.degrees(d0):.2f} deg -> "
        f"{m1:g} A/m, {math.degrees(d1):.2f} deg; "
        f"hold {seg.dwell_s:.3f} s"
    )


def _shutdown_context(node: SweepNode) -> None:
    node.flush()  # the last event and the zero field reach the driver and the recorder
    node.context.try_shutdown()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros sweep``.

    Runs the experiment once; 0 when done or interrupted, 1 on a failure (one line on
    stderr), 2 on invalid parameters.
    """
    made: list[SweepNode] = []

    def sweep() -> SweepNode:
        made.append(SweepNode())
        return made[-1]

    status = common.run_node(sweep, args)
    node = made[0] if made else None
    if status == 0 and node is not None and node.failure:
        print(f"sweep: error: {node.failure}", file=sys.stderr, flush=True)
        return EXIT_FAILURE
    return status


__all__ = ["SPECS", "SweepConfigError", "SweepNode", "SweepSummary", "main"]

if __name__ == "__main__":
    raise SystemExit(main())
