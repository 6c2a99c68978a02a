"""The bring-up's eyes on the graph: a node in the supervising process (``amscr rig``).

:class:`GraphMonitor` runs one rclpy context in the calling process (its own domain id,
loopback, no signal handlers of rclpy: Ctrl-C stays a ``KeyboardInterrupt`` of the
caller), spun by an executor in a background thread. It answers what a ROS-free
supervisor (:mod:`amscr_ros.bringup`) needs to ask, in plain Python values:

- :meth:`~GraphMonitor.count`: messages received on a topic (readiness: the graph flows);
- :meth:`~GraphMonitor.silent_s`: how long ago the last message of a topic arrived
  (a dead or hung coil driver);
- :meth:`~GraphMonitor.service_ready`, :meth:`~GraphMonitor.call_trigger`;
- :meth:`~GraphMonitor.lifecycle_state`, :meth:`~GraphMonitor.change_state`: the
  standard lifecycle services of a managed node (``<node>/get_state``,
  ``<node>/change_state``);
- :meth:`~GraphMonitor.rate_warnings`: the diagnostics statuses of nodes running below
  their configured rate (:class:`amscr_ros.nodes.common.Diagnostics`).

All names are relative to the monitor's ``namespace``, like the rig's own.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from amscr_ros.bags import topics
from amscr_ros.errors import AmscrError
from amscr_ros.nodes import common

MONITOR_NODE = "amscr_bringup"
TRANSITIONS = {
    "configure": Transition.TRANSITION_CONFIGURE,
    "activate": Transition.TRANSITION_ACTIVATE,
    "deactivate": Transition.TRANSITION_DEACTIVATE,
    "cleanup": Transition.TRANSITION_CLEANUP,
    "shutdown": Transition.TRANSITION_INACTIVE_SHUTDOWN,
    "unconfigured_shutdown": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
    "active_shutdown": Transition.TRANSITION_ACTIVE_SHUTDOWN,
}
"""Lifecycle transitions by name (lifecycle_msgs/Transition ids)."""
STATE_LABELS = {
    State.PRIMARY_STATE_UNKNOWN: "unknown",
    State.PRIMARY_STATE_UNCONFIGURED: "unconfigured",
    State.PRIMARY_STATE_INACTIVE: "inactive",
    State.PRIMARY_STATE_ACTIVE: "active",
    State.PRIMARY_STATE_FINALIZED: "finalized",
}


class LifecycleError(AmscrError):
    """A managed node could not be brought up (the message says why, in one line)."""


@dataclass(frozen=True)
class RateWarning:
    """A node's diagnostics say it runs below its configured rate."""

    node: str
    what: str
    achieved_hz: float
    configured_hz: float

    def describe(self) -> str:
        return (
            f"{self.node}: {self.what} at {self.achieved_hz:.1f} Hz, below its configured "
            f"{self.configured_hz:g} Hz"
        )


class GraphMonitor:
    """A monitoring node of the bring-up (see the module docstring).

    Parameters
    ----------
    domain_id : int
        ROS domain of the graph.
    namespace : str
        Namespace of the rig ("" for the root).
    watch : sequence of str
        Topics (names of :mod:`amscr_ros.bags.topics`) to count messages of, with their
        message types from there.
    """

    def __init__(self, *, domain_id: int, namespace: str = "", watch: Sequence[str] = ()) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(domain_id))
        self.node = Node(MONITOR_NODE, namespace=namespace or "", context=self.context)
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._last: dict[str, float] = {}  # monotonic time of the last message
        self._rates: dict[tuple[str, str], RateWarning] = {}
        self._clients: dict[tuple[type, str], Any] = {}
        self._subscriptions: dict[str, Any] = {}
        for topic in watch:
            self._watch(topic)
        if topics.DIAGNOSTICS not in watch:
            self._watch(topics.DIAGNOSTICS)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="graph monitor", daemon=True)
        self._thread.start()

    def _watch(self, topic: str) -> None:
        msg_type = _message_class(topics.topic_spec(topic).msgtype)
        self._counts[topic] = 0

        def received(msg: Any, topic: str = topic) -> None:
            with self._lock:
                self._counts[topic] += 1
                self._last[topic] = time.monotonic()
            if topic == topics.DIAGNOSTICS:
                self._on_diagnostics(msg)

        self._subscriptions[topic] = self.node.create_subscription(
            msg_type, topic, received, common.subscription_qos(topic)
        )

    def unwatch(self, *watched: str) -> None:
        """Stop counting these topics (their messages cost this process's CPU for nothing)."""
        for topic in watched:
            sub = self._subscriptions.pop(topic, None)
            if sub is not None:
                self.node.destroy_subscription(sub)

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self._executor.spin_once(timeout_sec=0.05)

    # -- topics -----------------------------------------------------------------------
    def count(self, topic: str) -> int:
        """Messages received on a watched ``topic`` so far."""
        with self._lock:
            return self._counts[topic]

    def silent_s(self, topic: str) -> float | None:
        """Seconds since the last message on a watched ``topic``; None before the first."""
        with self._lock:
            last = self._last.get(topic)
        return None if last is None else time.monotonic() - last

    # -- services ---------------------------------------------------------------------
    def _client(self, srv_type: type, name: str) -> Any:
        key = (srv_type, name)
        with self._lock:
            if key not in self._clients:
                self._clients[key] = self.node.create_client(srv_type, name)
            return self._clients[key]

    def service_ready(self, name: str, srv_type: type = Trigger) -> bool:
        """Whether a server of service ``name`` (relative) is there."""
        return bool(self._client(srv_type, name).service_is_ready())

    def _call(self, srv_type: type, name: str, request: Any, timeout_s: float) -> Any | None:
        client = self._client(srv_type, name)
        deadline = time.monotonic() + timeout_s
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                return None
            time.sleep(0.01)
        future = client.call_async(request)
        while not future.done():
            if time.monotonic() > deadline:
                future.cancel()
                return None
            time.sleep(0.005)
        return future.result()

    def call_trigger(self, name: str, *, timeout_s: float) -> tuple[bool, str]:
        """Call a std_srvs/Trigger service; (success, message), (False, why) when absent."""
        response = self._call(Trigger, name, Trigger.Request(), timeout_s)
        if response is None:
            return False, f"service {name} did not answer within {timeout_s:g} s"
        return bool(response.success), str(response.message)

    def lifecycle_state(self, node: str, *, timeout_s: float) -> str | None:
        """The lifecycle state label of managed node ``node`` ("active", ...); None if absent."""
        response = self._call(GetState, f"{node}/get_state", GetState.Request(), timeout_s)
        if response is None:
            return None
        state = response.current_state
        return str(state.label or STATE_LABELS.get(state.id, state.id))

    def change_state(self, node: str, transition: str, *, timeout_s: float) -> tuple[bool, str]:
        """Ask managed node ``node`` for ``transition`` (a key of :data:`TRANSITIONS`).

        Returns (success, the state after it or why it failed).
        """
        request = ChangeState.Request()
        request.transition.id = TRANSITIONS[transition]
        response = self._call(ChangeState, f"{node}/change_state", request, timeout_s)
        if response is None:
            return False, f"{node}/change_state did not answer within {timeout_s:g} s"
        after = self.lifecycle_state(node, timeout_s=timeout_s) or "unknown"
        if not response.success:
            return False, f"{node} refused to {transition} (state: {after})"
        return True, after

    def bring_up(
        self,
        node: str,
        *,
        timeout_s: float,
        abort: Callable[[], str | None] | None = None,
    ) -> None:
        """Configure, then activate managed node ``node``; each must succeed.

        Waits for ``<node>/get_state`` first. A first call right after discovery can lose
        its request or its answer (the server has not matched the client's writer or
        reply reader yet): then the node's state says whether the transition happened,
        and if not it is asked again, until ``timeout_s`` (per transition). ``abort()``
        returning a reason (the node's process died, ...) gives up at once.

        Raises
        ------
        LifecycleError
            The node is not there, refused a transition, or never reached the state.
        """
        deadline = time.monotonic() + timeout_s
        while self.lifecycle_state(node, timeout_s=1.0) is None:
            why = f"{node}/get_state did not answer within {timeout_s:g} s"
            self._give_up_if(abort, deadline, why)
        for transition, goal in (("configure", "inactive"), ("activate", "active")):
            deadline = time.monotonic() + timeout_s
            while True:
                ok, after = self.change_state(node, transition, timeout_s=5.0)
                if ok or self.lifecycle_state(node, timeout_s=5.0) == goal:
                    break
                if "did not answer" not in after:
                    raise LifecycleError(f"{node} could not {transition}: {after}")
                self._give_up_if(abort, deadline, f"{node} could not {transition}: {after}")

    @staticmethod
    def _give_up_if(abort: Callable[[], str | None] | None, deadline: float, why: str) -> None:
        """Raise :class:`LifecycleError`: ``abort()``'s reason, or ``why`` past ``deadline``."""
        reason = abort() if abort is not None else None
        if reason:
            raise LifecycleError(reason)
        if time.monotonic() > deadline:
            raise LifecycleError(why)

    # -- diagnostics ------------------------------------------------------------------
    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            for warning in rate_warnings_of(status):
                with self._lock:
                    self._rates[(warning.node, warning.what)] = warning

    def rate_warnings(self) -> list[RateWarning]:
        """The latest warning per (node, rate) whose last report was below the configured rate."""
        with self._lock:
            return list(self._rates.values())

    def take_rate_warnings(self) -> list[RateWarning]:
        """:meth:`rate_warnings`, and forget them (each is reported once until it recurs)."""
        with self._lock:
            out = list(self._rates.values())
            self._rates.clear()
        return out

    # -- end ----------------------------------------------------------------------------
    def close(self) -> None:
        """Stop spinning and shut the context down. Safe to call twice."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self) -> GraphMonitor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def rate_warnings_of(status: Any) -> Iterator[RateWarning]:
    """The rates a DiagnosticStatus reports below their configured value.

    The convention of :class:`amscr_ros.nodes.common.Diagnostics`: for each rate ``R``
    the keys ``R achieved (Hz)`` and ``R configured (Hz)``, and ``R below rate`` =
    ``true`` when the node judges it too low.
    """
    values = {kv.key: kv.value for kv in status.values}
    for key, flag in values.items():
        if not key.endswith(common.BELOW_RATE_SUFFIX) or flag != "true":
            continue
        what = key[: -len(common.BELOW_RATE_SUFFIX)]
        try:
            achieved = float(values[what + common.ACHIEVED_SUFFIX])
            configured = float(values[what + common.CONFIGURED_SUFFIX])
        except (KeyError, ValueError):
            continue
        node = status.name.split(":", 1)[0].strip() or status.hardware_id
        yield RateWarning(node, what, achieved, configured)


def _message_class(msgtype: str) -> type:
    """``package/msg/Name`` -> the rclpy message class."""
    import importlib

    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


__all__ = ["GraphMonitor", "RateWarning", "STATE_LABELS", "TRANSITIONS", "rate_warnings_of"]
