"""The real ROS 2 tools on the package: ``ros2 run``, ``ros2 launch`` (issue 7).

They run where the ROS 2 command-line and launch tools are installed (``make setup``
installs them into the venv from ``../shared/ros2-tools``, or a ROS 2 installation has
them); elsewhere they are skipped with the reason. Every process runs in the session's
domain on loopback, started and stopped through :mod:`amscr_ros.bringup` (SIGINT to the
whole process group: ``ros2 run`` passes no signal on).
"""

from __future__ import annotations

import shutil
import sys
import uuid
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from amscr_ros.bags import open_bag  # noqa: E402
from amscr_ros.bringup import NODES, NodeSpec  # noqa: E402
from amscr_ros.config_paths import known_configs  # noqa: E402

pytestmark = pytest.mark.ros

ROS2 = Path(sys.executable).parent / "ros2"
if not ROS2.is_file():
    found = shutil.which("ros2")
    ROS2 = Path(found) if found else ROS2
HAVE_ROS2 = ROS2.is_file()
needs_ros2 = pytest.mark.skipif(
    not HAVE_ROS2,
    reason="the ros2 CLI is not installed (make setup installs it from ../shared/ros2-tools)",
)

LONG = """\
name: long
description: a plan that is still running when the test stops it
steps:
  - {name: field on, set: {magnitude_a_per_m: 30000, direction_deg: 0}, dwell_s: 60}
"""


def one_frame_folder(tmp_path: Path) -> Path:
    """A folder holding one image, for the camera node."""
    import cv2
    import numpy as np

    folder = tmp_path / "frames"
    folder.mkdir(exist_ok=True)
    cv2.imwrite(str(folder / "frame.png"), np.full((48, 64), 200, np.uint8))
    return folder


def node_names(graph) -> set[str]:
    return {name for name, _ in graph.probe.node.get_node_names_and_namespaces()}


@needs_ros2
@pytest.mark.timeout(240)
@pytest.mark.parametrize("node", NODES)
def test_ros2_run_starts_each_node_and_ctrl_c_ends_it(
    graph, start_node, tmp_path: Path, node: str
) -> None:
    overrides: dict[str, object] = {
        # the lab camera replays a folder of one image (the machine has no camera)
        "camera": {"source": str(one_frame_folder(tmp_path)), "loop": True},
        "recorder": {"autostart": False, "output_dir": str(tmp_path)},
        "sweep": {
            "experiment": str(tmp_path / "long.yaml"),
            "record": False,
            "require_active_driver": False,
        },
    }.get(node, {})
    (tmp_path / "long.yaml").write_text(LONG)
    graph.start()
    # a name of its own: a node of that name from an earlier test (its process gone, its
    # entry still in the DDS graph) would pass the wait before this one even started, and
    # the Ctrl-C would reach only `ros2 run`, before it had spawned the node
    name = f"{node}_{uuid.uuid4().hex[:8]}"
    proc = start_node(NodeSpec(node, launcher="ros2", overrides=overrides, name=name))
    proc.wait_for(lambda: name in node_names(graph), timeout_s=120.0, what=f"{name} in the graph")
    assert proc.stop(grace_s=30.0) == 0, proc.output()
    assert "Traceback" not in proc.output(), proc.output()


def launch(start_node, tmp_path: Path, *arguments: str):
    """``ros2 launch amscr_ros rig.launch.py ARGS`` in ``tmp_path`` (bags land there)."""
    spec = NodeSpec(
        "launch",
        argv=(str(ROS2), "launch", "amscr_ros", "rig.launch.py", *arguments),
        label="ros2_launch",
    )
    return start_node(spec)


@needs_ros2
@pytest.mark.timeout(400)
def test_ros2_launch_runs_the_short_sweep_end_to_end(start_node, tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    proc = launch(start_node, tmp_path, "experiment:=short_sweep", f"bag_dir:={bags}")
    rc = proc.wait_exit(timeout_s=360.0)
    out = proc.output()
    assert rc == 0, out
    assert "sweep 'short_sweep' completed" in out, out
    (bag,) = [p for p in bags.iterdir() if (p / "metadata.yaml").is_file()]
    recorded = open_bag(bag)
    assert recorded.count("/experiment/events") >= 7  # START, 5 phases, END
    assert recorded.count("/coils/currents") > 0 and recorded.count("/tracker/tip") > 0


@needs_ros2
@pytest.mark.timeout(300)
def test_ros2_launch_with_an_unknown_experiment_fails_visibly(start_node, tmp_path: Path) -> None:
    proc = launch(start_node, tmp_path, "experiment:=nope", f"bag_dir:={tmp_path / 'bags'}")
    rc = proc.wait_exit(timeout_s=240.0)
    out = proc.output()
    assert rc != 0, out
    known = ", ".join(known_configs("experiments"))
    assert f"experiment 'nope' not found; known: {known}" in out, out
    assert "the sweep failed (exit status 2)" in out, out
