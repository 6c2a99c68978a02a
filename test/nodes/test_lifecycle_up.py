"""``python -m amscr_ros.nodes.lifecycle_up``: the launch file's bring-up of the driver.

It configures and activates a managed node with retries and exits 0 once it is active;
a node that is not there is one line and exit 1 (then the launch shuts down); bad
arguments exit 2.
"""

from __future__ import annotations

import math
import sys

import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import CoilCurrents  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.bringup import NodeSpec  # noqa: E402
from amscr_ros.config_paths import config_path  # noqa: E402
from amscr_ros.nodes import common  # noqa: E402

pytestmark = pytest.mark.ros


def lifecycle_up(start_node, *args: str):
    argv = (sys.executable, "-m", "amscr_ros.nodes.lifecycle_up", *args)
    return start_node(NodeSpec("lifecycle_up", argv=argv, label="lifecycle_up"))


def test_it_brings_the_coil_driver_to_active_and_exits_0(graph, start_node) -> None:
    driver = start_node(
        NodeSpec(
            "coil_driver",
            params_file=config_path("nodes", "coil_driver.yaml"),
            overrides={"command_timeout_s": math.inf},
            namespace="/rig7",
        )
    )
    graph.probe.listen(CoilCurrents, f"/rig7/{topics.COIL_CURRENTS}", common.RELIABLE_QOS)
    graph.start()
    up = lifecycle_up(start_node, "coil_driver", "--namespace", "/rig7", "--timeout-s", "120")
    assert up.wait_exit(timeout_s=240.0) == 0, up.output() + driver.output()
    assert "coil_driver configured and active" in up.output()
    assert "active: enabled" in driver.output()
    graph.wait_for(
        lambda: (
            (m := graph.probe.last(f"/rig7/{topics.COIL_CURRENTS}"))
            and m.state == CoilCurrents.STATE_ENABLED
        ),
        timeout=60.0,
        what="an enabled driver",
    )


def test_a_missing_node_is_one_line_and_exit_1(start_node) -> None:
    up = lifecycle_up(start_node, "no_such_driver", "--timeout-s", "2")
    assert up.wait_exit(timeout_s=120.0) == 1, up.output()
    (line,) = [ln for ln in up.output().splitlines() if "error" in ln]
    assert line.startswith("lifecycle_up: error: no_such_driver/get_state did not answer"), line
    assert "Traceback" not in up.output()


@pytest.mark.parametrize("args", [("coil_driver", "--timeout-s", "0"), ("--bogus",)])
def test_bad_arguments_exit_2(start_node, args: tuple[str, ...]) -> None:
    up = lifecycle_up(start_node, *args)
    assert up.wait_exit(timeout_s=60.0) == 2, up.output()
    assert "Traceback" not in up.output()
