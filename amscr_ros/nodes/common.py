"""What every node shares: the Jazzy ``main()`` runner, QoS profiles, the camera parameters.

Parameters are declared from specs with :mod:`amscr_ros.nodes.params`.

Nodes are thin adapters: message -> arrays -> core -> message. This module and
:mod:`amscr_ros.nodes.convert` are the only places that know rclpy idioms shared by all.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from amscr_ros.bags.topics import QOS_SENSOR_DATA, TOPICS
from amscr_ros.params import ParamSpec, specs_of

RELIABLE_QOS = QoSProfile(depth=10)
"""Commands and states: keep last 10, reliable, volatile (rig.md)."""
INPUT_QOS = QoSProfile(depth=100)
"""The predictor's field input: reliable like the publishers, but a deeper queue, so that
a callback that stalls for a few ms (a snap computed live) does not drop the fields that
arrive meanwhile (the predictor must see the history). Commands to the coil driver keep
the 10-deep queue: a backlog of stale requests would only add latency."""
SENSOR_QOS = qos_profile_sensor_data
"""Subscribers of sensor streams (images, camera info): best effort, keep last 5, the
sensor-data profile of REP 2003. It matches reliable and best-effort publishers alike, so
a consumer never stalls a driver and still gets frames from any camera driver."""
SENSOR_PUBLISHER_QOS = QoSProfile(
    depth=5, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE
)
"""Publishers of sensor streams: reliable, keep last 5 (REP 2003: sensor drivers publish
reliable, so that a reliable subscriber such as ``ros2 topic echo`` or a recorder asking
for every frame is served; keep-last 5 never blocks the publisher)."""


def _is_sensor_stream(topic: str) -> bool:
    """Whether ``topic`` (relative, or resolved: ``/rig2/camera/image_raw``) is a sensor stream."""
    name = topic.lstrip("/")
    spec = TOPICS.get(name) or next(
        (s for key, s in TOPICS.items() if name.endswith("/" + key)), None
    )
    return spec is not None and spec.qos == QOS_SENSOR_DATA


def publisher_qos(topic: str) -> QoSProfile:
    """The QoS a node publishes ``topic`` with: reliable for every topic of the graph.

    Sensor streams (``camera/image_raw``, ``camera/camera_info``) keep the last 5
    (:data:`SENSOR_PUBLISHER_QOS`), commands and states the last 10 (:data:`RELIABLE_QOS`).
    """
    return SENSOR_PUBLISHER_QOS if _is_sensor_stream(topic) else RELIABLE_QOS


def subscription_qos(topic: str) -> QoSProfile:
    """The QoS a node subscribes to ``topic`` with.

    The sensor-data profile (:data:`SENSOR_QOS`, best effort) for sensor streams, reliable
    keep-last 10 for commands and states (see :mod:`amscr_ros.bags.topics`).
    """
    return SENSOR_QOS if _is_sensor_stream(topic) else RELIABLE_QOS


def qos_for(topic: str) -> QoSProfile:
    """The subscription QoS of a topic (:func:`subscription_qos`; kept for callers of old).

    Publishers use :func:`publisher_qos`.
    """
    return subscription_qos(topic)


def flush_publishers(node: Node, publishers: Iterable[Any], timeout_s: float) -> None:
    """Wait until the subscribers have what ``publishers`` sent (reliable ones).

    A process may end right after its last messages (a driver's zero state, a sweep's
    ABORT), and a reliable message still in the writer's queue would then be lost. Best
    effort: at most ``timeout_s`` per publisher, nothing once the context is gone.
    """
    if not node.context.ok():
        return
    from rclpy.duration import Duration

    for pub in publishers:
        try:
            pub.wait_for_all_acked(Duration(seconds=timeout_s))
        except Exception:  # noqa: BLE001, S112 - best effort: the context is going
            continue


EXECUTOR_ENV = "AMSCR_EXECUTOR"


def make_executor() -> Any:
    """The executor the nodes spin in.

    The SingleThreadedExecutor, or with ``AMSCR_EXECUTOR=events`` rclpy's experimental
    EventsExecutor (Jazzy). The latter costs
    about half the CPU per timer tick in isolation, but here it broke the sweep's self-exit
    and Ctrl-C handling, and a coil driver with a 1 kHz timer published nothing under it
    (100 % CPU): an opt-in for experiments, not the default.
    """
    choice = os.environ.get(EXECUTOR_ENV, "single").strip().lower()
    if choice not in ("events", "single"):
        from amscr_ros.errors import InputError

        raise InputError(f"{EXECUTOR_ENV} must be 'events' or 'single', got {choice!r}")
    if choice == "events":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except ImportError:
            pass
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def _node_label(factory: Callable[..., Any]) -> str:
    module = sys.modules.get(getattr(factory, "__module__", ""), None)
    return str(getattr(module, "NODE_NAME", None) or getattr(factory, "__name__", "node"))


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """``main()`` the Jazzy way (ros2/demos), with the exit codes and signals of every node.

    1. SIGINT / SIGTERM are handled by :data:`amscr_ros.nodes.entry.STOP` (rclpy's own
       handlers are not installed): before ``rclpy.init`` (imports, argument checks) a
       signal ends the process at once; from ``rclpy.init`` on it is only recorded, the
       start goes no further than the step it is in (init, the node's constructor), and
       a spin ends within :data:`~amscr_ros.nodes.entry.SPIN_POLL_S`;
    2. the command line is checked (:func:`~amscr_ros.nodes.entry.check_arguments`:
       no unknown arguments, readable params files), then ``rclpy.init``, then the node
       (``factory()``: its parameters are validated from their specs);
    3. spin until a stop request or an external shutdown (``ExternalShutdownException``);
       a node with ``request_stop(reason)`` is asked first and may finish by itself
       (:func:`_spin`);
    4. always: the node leaves the executor, then its ``close()`` hook, if it has one,
       runs with the context still valid (so a coil driver can publish its zero state,
       a sweep can spin itself to wait for the recorder's answer), ``destroy_node()``,
       ``rclpy.try_shutdown()``.

    Returns the exit status: 0 finished or stopped by a signal; 2 bad input (an
    :class:`~amscr_ros.errors.InputError` or an rclpy parameter error: one line on
    stderr, ``<node>: error: ...``); 1 any other failure (one line, no traceback unless
    ``AMSCR_DEBUG`` is set). Discovery stays on the loopback interface unless the caller
    chose otherwise.
    """
    from rclpy.exceptions import ParameterException
    from rclpy.signals import SignalHandlerOptions

    from amscr_ros.errors import AmscrError, exit_status
    from amscr_ros.nodes import entry

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    stop = entry.STOP
    label = _node_label(factory)
    node: Node | None = None
    context = None
    executor = None
    status = entry.EXIT_OK

    def fail(code: int, err: BaseException) -> int:
        if code == entry.EXIT_FAILURE and os.environ.get("AMSCR_DEBUG"):
            import traceback

            traceback.print_exception(err)
        kind = "" if isinstance(err, AmscrError) else f"{type(err).__name__}: "
        print(f"{label}: error: {kind}{_one_line(err)}", file=sys.stderr, flush=True)
        return code

    try:
        stop.install()  # a signal held back until now (see entry.py) arrives here
        argv = entry.check_arguments(args)
        # From rclpy.init on a signal is only recorded, never raised: a KeyboardInterrupt
        # raised inside rclpy's C++ (a pybind11 call, a half-built executor) can be lost
        # or turned into another error. The start checks the request between its steps.
        stop.finish()
        if stop.requested is None:
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
            context = rclpy.get_default_context()
        if stop.requested is None:
            node = factory()
        if node is not None and stop.requested is None:
            executor = make_executor()
            executor.add_node(node)
            _spin(node, executor, context, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as err:  # noqa: BLE001 - the promise: one line, never a traceback
        status = fail(exit_status(err, input_errors=(ParameterException,)), err)
    finally:
        stop.finish()  # (again, if the start failed) no late signal cuts close() short
        status = _finish(node, executor, context, status, fail)
    return status


def _spin(node: Node, executor: Any, context: Any, stop: Any) -> None:
    """Spin until a stop request or an external shutdown.

    A node with a ``request_stop(reason)`` method is asked to finish by itself on the
    first signal (it keeps spinning until it shuts its context down, e.g. the sweep's
    abort, which waits for the recorder); a second signal ends the spin at once.
    """
    import signal as _signal

    from amscr_ros.nodes import entry

    asked = False
    while context.ok():
        if stop.requested is not None and not asked:
            request = getattr(node, "request_stop", None)
            if not callable(request):
                return
            request(f"interrupted by {_signal.Signals(stop.requested).name}")
            asked = True
        elif asked and stop.count > 1:
            return
        executor.spin_once(timeout_sec=entry.SPIN_POLL_S)


def _finish(
    node: Node | None, executor: Any, context: Any, status: int, fail: Callable[..., int]
) -> int:
    """Close, destroy, shut down; the status, or 1 if ``close()`` failed.

    The node leaves the executor first, so that ``close()`` may spin it itself (e.g. to
    wait for a service answer).
    """
    from amscr_ros.nodes import entry

    if executor is not None:
        if node is not None:
            executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)
    if node is not None:
        close = getattr(node, "close", None)
        try:
            if callable(close):
                close()
        except Exception as err:  # noqa: BLE001 - still destroy the node, one line
            status = fail(entry.EXIT_FAILURE, err)
        node.destroy_node()
    if context is not None:
        rclpy.try_shutdown(context=context)
    return status


def camera_specs(*, fps: bool = False) -> tuple[ParamSpec, ...]:
    """The camera parameters of rig_sim and the tracker: :class:`CameraSpec`'s fields.

    Their ranges and defaults are :class:`~amscr_ros.rig.camera.CameraSpec`'s
    ``spec_field`` metadata, so both nodes describe the camera with the same names,
    defaults and ranges. Read-only; ``fps`` (may change at run time) only if asked for.
    """
    from amscr_ros.rig.camera import CameraSpec

    specs = []
    for spec in specs_of(CameraSpec):
        if spec.name == "fps":
            if fps:
                specs.append(dataclasses.replace(spec, read_only=False))
        else:
            specs.append(spec)
    return tuple(specs)


def camera_from(values: Mapping[str, Any], **fields: Any) -> Any:
    """The :class:`~amscr_ros.rig.camera.CameraSpec` of declared camera parameter values.

    ``fields`` are set directly (e.g. ``fps`` on the tracker, which has no such
    parameter). Raises CameraError (one line) when the fields disagree with each other.
    """
    from amscr_ros.rig.camera import CameraSpec

    names = {spec.name for spec in specs_of(CameraSpec)}
    kwargs = {k: v for k, v in values.items() if k in names}
    kwargs.update(fields)
    return CameraSpec(**kwargs)


def publish(node: Node, publisher: Any, msg: Any) -> bool:
    """Publish ``msg`` unless the node's context is shutting down; True if published.

    A timer or subscription callback that is running when Ctrl-C / SIGTERM shuts the
    context down would otherwise fail with "publisher's context is invalid" and turn a
    clean stop into a traceback. Any failure while the context is still valid is raised.
    """
    if not node.context.ok():
        return False
    try:
        publisher.publish(msg)
    except Exception:
        if node.context.ok():
            raise
        return False
    return True


# --- diagnostics ---------------------------------------------------------------------
ACHIEVED_SUFFIX = " achieved (Hz)"
CONFIGURED_SUFFIX = " configured (Hz)"
BELOW_RATE_SUFFIX = " below rate"
DROPPED_SUFFIX = " dropped"
RATE_TOLERANCE = 0.9
"""A rate below this fraction of its configured value is reported (WARN, ``below rate``)."""
DIAGNOSTICS_PERIOD_S = 1.0


class RateMeter:
    """Counts events (messages published, steps done) and gives the rate between two reports.

    ``configured_hz`` is what the node was configured for; ``expected`` (a bool, or a
    callable giving one) says whether the rate should be there now (a sweep publishes only
    while it runs): a rate is judged only over a window at whose start and end it was
    expected; otherwise it is reported but never judged.
    """

    def __init__(
        self, what: str, configured_hz: float, *, expected: bool | Callable[[], bool] = True
    ) -> None:
        self.what = what
        self.configured_hz = float(configured_hz)
        self.expected = expected
        self.total = 0
        self._count = 0
        self._since_ns: int | None = None
        self._expected_since = False
        self.achieved_hz = float("nan")
        self.below = False

    def _expected_now(self) -> bool:
        return bool(self.expected() if callable(self.expected) else self.expected)

    def tick(self, n: int = 1) -> None:
        """``n`` more events (called from the node's callbacks)."""
        self._count += n
        self.total += n

    def sample(self, now_ns: int) -> float:
        """The rate since the previous sample (node clock), Hz; NaN at the first sample."""
        expected = self._expected_now()
        if self._since_ns is None or now_ns <= self._since_ns:
            self._since_ns = now_ns
            self._count = 0
            self._expected_since = expected
            self.achieved_hz = float("nan")
            self.below = False
            return self.achieved_hz
        self.achieved_hz = self._count / ((now_ns - self._since_ns) * 1e-9)
        self._since_ns = now_ns
        self._count = 0
        self.below = bool(
            expected
            and self._expected_since
            and self.configured_hz > 0
            and self.achieved_hz < RATE_TOLERANCE * self.configured_hz
        )
        self._expected_since = expected
        return self.achieved_hz


class Diagnostics:
    """The ``diagnostics`` of one node: rates against configured, dropped inputs, its values.

    Publishes one diagnostic_msgs/DiagnosticStatus named ``"<node>: <name>"`` on
    ``diagnostics`` every ``period_s`` (node clock, so sim time too):

    - for each :meth:`rate` ``R``: ``R achieved (Hz)``, ``R configured (Hz)`` and
      ``R below rate`` (``true`` when an expected rate is below
      :data:`RATE_TOLERANCE` of its configured value; the level is then WARN);
    - for each :meth:`dropped` input ``I``: ``I dropped``, the total so far;
    - each :meth:`value` (node-specific: a tracker's validity rate, the predictor's live
      continuation time);
    - level and message: the worst of the rates and of the node's own :meth:`check`.

    The bring-up (:class:`amscr_ros.nodes.monitor.GraphMonitor`) reads the ``below rate``
    keys and logs a warning for the node.

    Parameters
    ----------
    node : rclpy.node.Node
    name : str, optional
        What the status is about (default: the node's name).
    hardware_id : str
    period_s : float
        Report period, s.
    """

    OK, WARN, ERROR = 0, 1, 2

    def __init__(
        self,
        node: Node,
        *,
        name: str = "",
        hardware_id: str = "",
        period_s: float = DIAGNOSTICS_PERIOD_S,
    ) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from amscr_ros.bags.topics import DIAGNOSTICS

        self.node = node
        self.name = name or node.get_name()
        self.hardware_id = hardware_id
        self._array_type = DiagnosticArray
        self._rates: dict[str, RateMeter] = {}
        self._dropped: dict[str, int] = {}
        self._values: dict[str, Callable[[], Any]] = {}
        self._checks: list[Callable[[], tuple[int, str] | None]] = []
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, publisher_qos(DIAGNOSTICS))
        self._timer = node.create_timer(period_s, self.report)
        self.last: Any = None  # the last DiagnosticStatus published (for tests)

    def rate(
        self, what: str, configured_hz: float, *, expected: bool | Callable[[], bool] = True
    ) -> RateMeter:
        """A :class:`RateMeter` reported under ``what`` (call its ``tick()``)."""
        meter = RateMeter(what, configured_hz, expected=expected)
        self._rates[what] = meter
        return meter

    def dropped(self, what: str, n: int = 1) -> None:
        """``n`` more inputs of kind ``what`` dropped (invalid, late, refused)."""
        self._dropped[what] = self._dropped.get(what, 0) + n

    def dropped_count(self, what: str) -> int:
        return self._dropped.get(what, 0)

    def value(self, key: str, get: Callable[[], Any]) -> None:
        """Report ``get()`` under ``key`` at each report (floats with 4 significant digits)."""
        self._values[key] = get

    def check(self, get: Callable[[], tuple[int, str] | None]) -> None:
        """A node-specific judgement: ``get()`` -> (level, message) or None (all well)."""
        self._checks.append(get)

    def status(self) -> Any:
        """The DiagnosticStatus of now (samples the rates)."""
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        now = self.node.get_clock().now().nanoseconds
        level, messages = self.OK, []
        values: list[tuple[str, str]] = []
        for what, meter in self._rates.items():
            achieved = meter.sample(now)
            values += [
                (what + ACHIEVED_SUFFIX, _fmt(achieved)),
                (what + CONFIGURED_SUFFIX, _fmt(meter.configured_hz)),
                (what + BELOW_RATE_SUFFIX, "true" if meter.below else "false"),
            ]
            if meter.below:
                level = max(level, self.WARN)
                messages.append(f"{what} at {achieved:.1f} Hz, below {meter.configured_hz:g} Hz")
        for what, count in self._dropped.items():
            values.append((what + DROPPED_SUFFIX, str(count)))
        for key, get in self._values.items():
            try:
                values.append((key, _fmt(get())))
            except Exception as err:  # noqa: BLE001 - a report must not kill the node
                values.append((key, f"error: {err}"))
        for check in self._checks:
            verdict = check()
            if verdict is not None:
                level = max(level, int(verdict[0]))
                messages.append(verdict[1])
        st = DiagnosticStatus()
        st.level = bytes([level])
        st.name = f"{self.node.get_name()}: {self.name}"
        st.hardware_id = self.hardware_id
        st.message = "; ".join(messages) if messages else "ok"
        st.values = [KeyValue(key=k, value=v) for k, v in values]
        return st

    def report(self) -> None:
        """Publish the status now (the timer calls it every period)."""
        if not self.node.context.ok():
            return
        st = self.status()
        self.last = st
        msg = self._array_type()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [st]
        publish(self.node, self._pub, msg)


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
