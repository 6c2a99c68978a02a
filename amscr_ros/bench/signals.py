"""``amscr bench --only signals``: how fast a node stops on Ctrl-C at any moment of its life.

Issue 8 asks that SIGINT (Ctrl-C) and SIGTERM stop a node within 2 s at any moment; the
tests only check that it stops, cleanly, within a generous bound
(test/nodes/test_signals.py), because a time on a loaded machine is no test. Here the
time is measured: each node is started through :mod:`amscr_ros.bringup` (as the rig
starts it: SIGINT/SIGTERM blocked until the node's handler exists), the signal is sent
at fixed delays after the start (during the interpreter's start-up, the imports,
``rclpy.init``, the constructor) and once the node spins (its start-up line logged),
and the time from the signal to the end of the process is taken, with its exit status
and whether the output holds a traceback or rclpy's "Failed to publish log message to
rosout". One start at a time, so the starts do not compete with each other.
"""

from __future__ import annotations

import math
import os
import re
import signal
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from amscr_ros.bench.common import SectionResult
from amscr_ros.bringup import NodeProcess, NodeSpec, WaitTimeout, domain_id, ros_environment

__all__ = ["StopSample", "bench_signals", "section_signals"]

DELAYS_S = (0.0, 0.3, 1.0)
"""Signal this long after the start (s); plus once the node spins."""
TARGET_S = 2.0
BOUND_S = 30.0
"""Give up waiting for the end after this long (then the sample says so)."""
READY_TIMEOUT_S = 120.0
READY = {
    "coil_driver": "coil driver (",
    "rig_sim": "simulated rig:",
    "tracker": "tracker:",
    "predictor": "predicting",
    "recorder": "recorder on",
    "sweep": "starting in",
}
"""A line each node logs once it is constructed (it spins right after)."""
NOISE = ("Traceback", "Failed to publish log message to rosout")


@dataclass(frozen=True)
class StopSample:
    """One stop: node, signal, when it was sent, how long the end took, how it ended."""

    node: str
    signal: str
    when: str
    stop_s: float
    returncode: int | None
    noise: bool

    @property
    def clean(self) -> bool:
        return self.returncode == 0 and not self.noise


def _overrides(node: str, folder: Path) -> dict[str, Any]:
    if node == "sweep":  # still waiting when it is stopped
        return {"experiment": "short_sweep", "start_delay_s": 600.0}
    if node == "recorder":
        return {"output_dir": str(folder), "autostart": False}
    return {}


def _one(
    node: str, sig: int, delay_s: float | None, env: dict[str, str], folder: Path
) -> StopSample:
    spec = NodeSpec(node, launcher="script", overrides=_overrides(node, folder))
    proc = NodeProcess(spec, env=env, cwd=folder).start()
    when = "spinning" if delay_s is None else f"{delay_s:g} s after start"
    try:
        if delay_s is None:
            try:
                proc.wait_for_output(re.escape(READY[node]), timeout_s=READY_TIMEOUT_S)
            except WaitTimeout:
                when = "spinning (never logged it was up)"
        else:
            time.sleep(delay_s)
        t0 = time.monotonic()
        proc.signal(sig)
        try:
            code: int | None = proc.wait_exit(timeout_s=BOUND_S)
        except WaitTimeout:
            code = None
        stop_s = time.monotonic() - t0
    finally:
        proc.stop()
    out = proc.output()
    return StopSample(
        node,
        signal.Signals(sig).name,
        when,
        stop_s if code is not None else math.inf,
        code,
        any(n in out for n in NOISE),
    )


def bench_signals(*, quick: bool = False) -> list[StopSample]:
    """Every node, SIGINT at each delay and while spinning, SIGTERM while spinning."""
    nodes = ("coil_driver", "predictor") if quick else tuple(READY)
    env = ros_environment(domain=domain_id("bench"))
    samples = []
    with tempfile.TemporaryDirectory(prefix="amscr_signals_") as tmp:
        folder = Path(tmp)
        for node in nodes:
            for delay in (*DELAYS_S, None):
                samples.append(_one(node, signal.SIGINT, delay, env, folder))
            samples.append(_one(node, signal.SIGTERM, None, env, folder))
    return samples


def section_signals(options: Any) -> SectionResult:
    """``amscr bench --only signals``: the block in docs/benchmarks.md."""
    load0 = os.getloadavg()[0]
    samples = bench_signals(quick=options.quick)
    load1 = os.getloadavg()[0]
    lines = [
        "## Stopping a node: SIGINT / SIGTERM at any moment",
        "",
        "Each node started through the bring-up, the signal sent "
        f"{', '.join(f'{d:g}' for d in DELAYS_S)} s after the start and once it spins "
        "(SIGTERM: once it spins); the time from the "
        f"signal to the end of the process. Load average {load0:.2f} before, {load1:.2f} "
        f"after ({os.cpu_count()} cores).",
        "",
        "| node | slowest stop | median stop | status 0, no traceback, no rosout noise "
        "| target | met |",
        "|---|---|---|---|---|---|",
    ]
    nodes = list(dict.fromkeys(s.node for s in samples))
    for node in nodes:
        mine = [s for s in samples if s.node == node]
        times = sorted(s.stop_s for s in mine)
        worst = max(mine, key=lambda s: s.stop_s)
        clean = sum(s.clean for s in mine)
        met = worst.stop_s <= TARGET_S and clean == len(mine)
        median = times[len(times) // 2]
        lines.append(
            f"| {node} | {worst.stop_s:.2f} s ({worst.signal}, {worst.when}) | "
            f"{median:.2f} s | {clean} of {len(mine)} | <= {TARGET_S:g} s, clean | "
            f"{'yes' if met else 'no'} |"
        )
    return SectionResult(lines, [s.__dict__ for s in samples])
