"""`amscr rig` with a coil driver that dies or goes silent in the middle of the experiment.

The bring-up (and the sweep, which watches the driver's currents itself) must notice it,
stop the rig and end with one clear line and exit status 1 (issue 8 item 1).
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import psutil
import pytest

pytest.importorskip("rclpy")

from amscr_ros.bringup import NodeProcess, NodeSpec  # noqa: E402

pytestmark = pytest.mark.ros

LONG = """\
name: long
description: a field held long enough for the driver to fail during it
steps:
  - {name: field on, set: {magnitude_a_per_m: 30000, direction_deg: 30}, dwell_s: 120}
  - {name: field off, set: {magnitude_a_per_m: 0}, dwell_s: 0.2}
"""


def start_rig(start_node, tmp_path: Path) -> NodeProcess:
    plan = tmp_path / "long.yaml"
    plan.write_text(LONG)
    amscr = Path(sys.executable).parent / "amscr"
    argv = (str(amscr), "rig", "--experiment", str(plan), "--bag-dir", str(tmp_path / "bags"))
    spec = NodeSpec("amscr rig", argv=(*argv, "--name", "run", "--no-replay"), label="amscr_rig")
    return start_node(spec, cwd=tmp_path)  # its log/ folder in the test's folder


def node_of(rig: NodeProcess, node: str) -> psutil.Process:
    """The process of ``node`` among those ``amscr rig`` started."""
    for child in psutil.Process(rig.pid).children(recursive=True):
        try:
            cmd = child.cmdline()
        except psutil.NoSuchProcess:
            continue
        # python -m amscr_ros.nodes <node> --ros-args ... (amscr_ros.bringup.node_command)
        for i in range(len(cmd) - 2):
            if cmd[i : i + 3] == ["-m", "amscr_ros.nodes", node]:
                return child
    raise LookupError(f"no {node} process under amscr rig")


def wait_running(rig: NodeProcess) -> None:
    rig.wait_for_output(r"starting the sweep", timeout_s=240.0)
    rig.wait_for(lambda: node_of(rig, "sweep"), timeout_s=60.0, what="the sweep process")


def error_lines(rig: NodeProcess) -> list[str]:
    return [line for line in rig.output().splitlines() if line.startswith("amscr: error:")]


@pytest.mark.timeout(400)
def test_a_killed_driver_ends_the_run_with_one_line(start_node, tmp_path: Path) -> None:
    rig = start_rig(start_node, tmp_path)
    wait_running(rig)
    node_of(rig, "coil_driver").send_signal(signal.SIGKILL)
    assert rig.wait_exit(timeout_s=120.0) == 1, rig.output()
    (line,) = error_lines(rig)
    # the bring-up sees the process end; a starved bring-up may hear it from the sweep first
    assert (
        "coil_driver: stopped unexpectedly (killed by SIGKILL" in line
        or "coil driver lost" in line
    ), line
    assert "Traceback" not in rig.output()


@pytest.mark.timeout(400)
def test_a_silent_driver_ends_the_run_with_one_line(start_node, tmp_path: Path) -> None:
    rig = start_rig(start_node, tmp_path)
    wait_running(rig)
    driver = node_of(rig, "coil_driver")
    driver.send_signal(signal.SIGSTOP)  # alive, but publishes nothing
    try:
        assert rig.wait_exit(timeout_s=120.0) == 1, rig.output()
    finally:
        if driver.is_running():
            driver.send_signal(signal.SIGCONT)
    (line,) = error_lines(rig)
    assert "coil driver silent" in line or "coil driver lost" in line, line
    assert "Traceback" not in rig.output()
