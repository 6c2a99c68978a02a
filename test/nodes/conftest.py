"""Fixtures for the in-process node tests.

One rclpy context per module, a spinning executor, a probe node. Every node of a test runs
in one :class:`rclpy.executors.SingleThreadedExecutor` spun in a background thread; the
test thread publishes through a probe node and waits on conditions with timeouts
(:meth:`Graph.wait_for`), never on fixed sleeps.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from amscr_ros.bringup import (
    NodeProcess,
    NodeSpec,
    WaitTimeout,
    ros_environment,
    stop_all,
    wait_until,
)

try:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
except ImportError:  # the ros-marked tests are skipped by the root conftest
    rclpy = None
    Node = object  # type: ignore[assignment,misc]

WAIT_S = 30.0  # longest wait for one condition, s (generous: the machine may be loaded)
POLL_S = 0.005


@pytest.fixture(scope="module")
def ros_context() -> Iterator[Any]:
    """A fresh rclpy context for the module (init once, shutdown at the end)."""
    if rclpy is None:
        pytest.skip("needs rclpy")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


class Probe:
    """A test node that records every message of the topics it listens to."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.messages: dict[str, list[Any]] = {}
        self._lock = threading.Lock()

    def listen(self, msg_type: type, topic: str, qos: Any) -> None:
        self.messages[topic] = []

        def record(msg: Any) -> None:
            with self._lock:
                self.messages[topic].append(msg)

        self.node.create_subscription(msg_type, topic, record, qos)

    def got(self, topic: str) -> list[Any]:
        """A snapshot of the messages received on ``topic``."""
        with self._lock:
            return list(self.messages[topic])

    def last(self, topic: str) -> Any | None:
        with self._lock:
            msgs = self.messages[topic]
            return msgs[-1] if msgs else None

    def clear(self, topic: str) -> None:
        with self._lock:
            self.messages[topic].clear()


class Graph:
    """Nodes spun by one executor in a background thread, plus a probe node."""

    def __init__(self, context: Any) -> None:
        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.nodes: list[Node] = []
        self.probe = Probe(self.add(Node("probe", context=context)))
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def add(self, node: Node) -> Node:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def start(self) -> None:
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        # spin_once in a loop that the test thread can stop: shutting the executor down
        # while it spins in another thread races with its guard conditions
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for(
        self, condition: Callable[[], Any], timeout: float = WAIT_S, what: str = "condition"
    ) -> Any:
        """Poll ``condition`` until it is truthy; return its value, or fail after ``timeout`` s.

        An exception raised by the condition counts as "not yet"; the last one is named
        in the failure message (:func:`amscr_ros.bringup.wait_until`).
        """
        try:
            return wait_until(condition, timeout_s=timeout, what=what, poll_s=POLL_S)
        except WaitTimeout as err:
            pytest.fail(str(err))

    def wait_matched(self, publisher: Any, count: int = 1) -> None:
        self.wait_for(
            lambda: publisher.get_subscription_count() >= count,
            what=f"subscribers of {publisher.topic_name}",
        )

    def call(self, client: Any, request: Any, timeout: float = WAIT_S) -> Any:
        """Call a service from the test thread (the executor thread runs the client's node)."""
        self.wait_for(
            lambda: client.service_is_ready(), timeout, what=f"service {client.srv_name}"
        )
        future = client.call_async(request)
        self.wait_for(future.done, timeout, what=f"response of {client.srv_name}")
        return future.result()

    def stop(self) -> None:
        """Stop spinning (waits for the running callbacks); idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self.executor.shutdown(timeout_sec=5.0)

    def close(self) -> None:
        self.stop()
        for node in self.nodes:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()


@pytest.fixture
def graph(ros_context: Any) -> Iterator[Graph]:
    g = Graph(ros_context)
    try:
        yield g
    finally:
        g.close()


REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def start_node(tmp_path: Path) -> Iterator[Callable[..., NodeProcess]]:
    """``start_node(spec, cwd=REPO)``: a process in the session's domain, stopped after the test.

    Its output is in ``process.output()`` and in ``<tmp_path>/<name>.log``.
    """
    env = ros_environment(domain=int(os.environ["ROS_DOMAIN_ID"]))
    started: list[NodeProcess] = []

    def start(spec: NodeSpec, cwd: Path = REPO) -> NodeProcess:
        proc = NodeProcess(spec, env=env, log_path=tmp_path / f"{spec.display}.log", cwd=cwd)
        started.append(proc)
        return proc.start()

    try:
        yield start
    finally:
        stop_all(started)
