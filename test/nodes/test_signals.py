"""Ctrl-C and SIGTERM at any moment of a node's life: it stops, cleanly and quietly.

Each case starts a node process, sends SIGINT or SIGTERM early (during start-up: imports,
``rclpy.init``, the node's constructor) or late (while it spins), and asserts that the
process ends within a generous bound (the bound is a hang detector, not a timing target:
the 2 s goal is measured by ``amscr bench --only signals``), with status 0, without a
traceback and without rclpy's "Failed to publish log message to rosout".

Nodes are started through :mod:`amscr_ros.bringup`, which starts them with SIGINT/SIGTERM
blocked: the node unblocks them once its handler is installed (amscr_ros/nodes/entry.py),
so an early signal is held, never lost, whatever the start-up phase it falls into. The unit part
checks the argument checks and the handler's two phases in-process.
"""

from __future__ import annotations

import os
import re
import signal
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from amscr_ros.bringup import NodeProcess, NodeSpec, WaitTimeout, ros_environment  # noqa: E402
from amscr_ros.nodes import entry  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.timeout(600)]

STOP_BOUND_S = 10.0  # generous: a hang detector on a loaded 2-core machine
READY_TIMEOUT_S = 120.0
PARALLEL = 3
NOISE = ("Traceback", "Failed to publish log message to rosout", "KeyboardInterrupt")
READY = {
    "coil_driver": "coil driver (",
    "predictor": "predicting",
    "tracker": "tracker:",
    "sweep": "starting in",
}
ENV = ros_environment(domain=int(os.environ["ROS_DOMAIN_ID"]))


@dataclass(frozen=True)
class Case:
    node: str
    sig: int
    when: str  # "start": right after spawning; "spin": once the node logged it is up

    @property
    def id(self) -> str:
        return f"{self.node}-{signal.Signals(self.sig).name}-{self.when}"

    def spec(self) -> NodeSpec:
        overrides: dict[str, object] = {}
        if self.node == "sweep":  # a long delay: the sweep is still waiting when stopped
            overrides = {"experiment": "short_sweep", "start_delay_s": 600.0}
        return NodeSpec(self.node, launcher="script", overrides=overrides, label=self.id)


@dataclass
class Outcome:
    returncode: int | None
    stop_s: float
    output: str
    ready: bool


def run_case(case: Case, folder: Path) -> Outcome:
    # started with SIGINT/SIGTERM blocked (bringup does that for package nodes)
    proc = NodeProcess(case.spec(), env=ENV, log_path=folder / f"{case.id}.log", cwd=folder)
    proc.start()
    ready = False
    try:
        if case.when == "spin":
            try:
                proc.wait_for_output(re.escape(READY[case.node]), timeout_s=READY_TIMEOUT_S)
                ready = True
            except WaitTimeout:
                pass
        t0 = time.monotonic()
        proc.signal(case.sig)
        try:
            code: int | None = proc.wait_exit(timeout_s=STOP_BOUND_S)
        except WaitTimeout:
            code = None
        stop_s = time.monotonic() - t0
    finally:
        proc.stop()
    return Outcome(code, stop_s, proc.output(), ready)


CASES = [
    Case(node, sig, when)
    for node in ("coil_driver", "predictor")
    for sig in (signal.SIGINT, signal.SIGTERM)
    for when in ("start", "spin")
] + [Case("tracker", signal.SIGINT, "spin"), Case("sweep", signal.SIGTERM, "spin")]


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Outcome]:
    root = tmp_path_factory.mktemp("signals")
    with ThreadPoolExecutor(max_workers=PARALLEL) as pool:
        futures = {c.id: pool.submit(run_case, c, root) for c in CASES}
        return {name: fut.result() for name, fut in futures.items()}


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_a_signal_stops_the_node_cleanly(case: Case, outcomes: dict[str, Outcome]) -> None:
    got = outcomes[case.id]
    what = f"status {got.returncode} {got.stop_s:.1f} s after the signal; output:\n{got.output}"
    if case.when == "spin":
        assert got.ready, what
    assert got.stop_s < STOP_BOUND_S, what
    assert got.returncode == 0, what
    for noise in NOISE:
        assert noise not in got.output, what


# -- in-process units ------------------------------------------------------------------
def test_check_arguments_refuses_what_is_not_ros() -> None:
    assert entry.check_arguments(["coil_driver", "--ros-args", "-p", "rate_hz:=5.0"])
    assert entry.check_arguments(["-c", "--ros-args", "-r", "__ns:=/rig1"])  # python -c
    with pytest.raises(entry.ArgumentError, match="unknown argument '--bogus'"):
        entry.check_arguments(["coil_driver", "--bogus"])
    with pytest.raises(entry.ArgumentError, match="unknown ROS argument '--nope'"):
        entry.check_arguments(["coil_driver", "--ros-args", "--nope"])
    with pytest.raises(entry.ArgumentError, match="invalid ROS arguments: .*-p rate_hz") as info:
        entry.check_arguments(["coil_driver", "--ros-args", "-p", "rate_hz"])
    assert "/project/src" not in str(info.value) and "\n" not in str(info.value)


def test_params_files_are_checked_before_rcl(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("coil_driver:\n  ros__parameters:\n    rate_hz: [1,\n")
    with pytest.raises(entry.ArgumentError, match=r"bad.yaml: YAML syntax error at line 4"):
        entry.check_arguments(["x", "--ros-args", "--params-file", str(bad)])
    flat = tmp_path / "flat.yaml"
    flat.write_text("rate_hz: 5.0\n")
    with pytest.raises(entry.ArgumentError, match="section 'rate_hz' must have a ros__parameters"):
        entry.check_arguments(["x", "--ros-args", "--params-file", str(flat)])
    assert entry.params_files(["x", "--params-file", "a", "--ros-args", "--params-file", "b"]) == [
        Path("b")
    ]


def test_stop_signals_raise_while_starting_and_are_recorded_after() -> None:
    stop = entry.StopSignals()
    with pytest.raises(KeyboardInterrupt):
        stop._handler(signal.SIGTERM, None)
    assert stop.requested == signal.SIGTERM
    stop.finish()
    stop._handler(signal.SIGINT, None)  # recorded, not raised
    assert stop.requested == signal.SIGINT


def test_a_node_with_request_stop_is_asked_to_finish_first() -> None:
    from amscr_ros.nodes import common

    class Node:
        reason = ""
        ticks_left: int | None = None

        def request_stop(self, reason: str) -> None:
            self.reason, self.ticks_left = reason, 3  # finishes 3 spins later by itself

    class Context:
        def __init__(self, node: Node) -> None:
            self.node = node

        def ok(self) -> bool:
            return self.node.ticks_left is None or self.node.ticks_left > 0

    class Executor:
        def __init__(self, node: Node, stop: entry.StopSignals) -> None:
            self.node, self.stop, self.spins = node, stop, 0

        def spin_once(self, timeout_sec: float) -> None:
            self.spins += 1
            if self.spins == 2:  # a signal arrives while spinning
                self.stop._handler(signal.SIGTERM, None)
            if self.node.ticks_left is not None:
                self.node.ticks_left -= 1

    node, stop = Node(), entry.StopSignals()
    stop.finish()
    executor = Executor(node, stop)
    common._spin(node, executor, Context(node), stop)
    assert node.reason == "interrupted by SIGTERM" and node.ticks_left == 0
    assert executor.spins == 5  # kept spinning until the node shut its context down
    # a second signal ends the spin at once; a node without the hook stops at the first
    node2, stop2 = Node(), entry.StopSignals()
    stop2.finish()
    executor2 = Executor(node2, stop2)
    node2.request_stop = lambda reason: stop2._handler(signal.SIGINT, None)  # type: ignore[method-assign]
    common._spin(node2, executor2, Context(node2), stop2)
    assert stop2.count == 2 and executor2.spins == 3  # the spin after asking, then out
    plain, stop3 = object(), entry.StopSignals()
    stop3.finish()
    stop3._handler(signal.SIGINT, None)
    common._spin(plain, Executor(Node(), stop3), Context(Node()), stop3)  # returns at once
