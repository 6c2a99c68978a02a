"""The one home that starts and supervises the node processes of the amscr_ros graph.

Used by the ``amscr rig`` bring-up, the benchmarks and the tests (no ad-hoc ``Popen`` of
nodes elsewhere):

- :mod:`~amscr_ros.bringup.domain`: the one rule for the ROS domain id
  (:func:`domain_id`) and the environment of a node process (:func:`ros_environment`:
  loopback discovery, domain, log folder);
- :mod:`~amscr_ros.bringup.process`: :class:`NodeSpec` (node, params file, ``-p``
  overrides, remaps, namespace, log level, sim time) -> :func:`node_command`;
  :class:`NodeProcess` (start, output and log file, wait on a condition that gives up
  when the process dies, stop: SIGINT, grace, SIGTERM, SIGKILL); :class:`NodeGroup`
  (the processes of one graph, which one died, stop them all);
- :mod:`~amscr_ros.bringup.wait`: :func:`wait_until` (a condition with a time-out; an
  exception counts as "not yet");
- :mod:`~amscr_ros.bringup.names`: :func:`validate_name` for names that become paths;
- :mod:`~amscr_ros.bringup.rig`: the simulated rig's bring-up (:func:`plan_rig`,
  :func:`run_rig`), the work of ``amscr rig``.

Process management is ROS-free; what needs rclpy (watching topics, lifecycle calls) is
:mod:`amscr_ros.nodes.monitor`, imported only by :func:`run_rig`.
"""

from __future__ import annotations

from amscr_ros.bringup.domain import MAX_DOMAIN_ID, domain_id, ros_environment
from amscr_ros.bringup.errors import BringupError, BringupInputError, WaitTimeout
from amscr_ros.bringup.names import validate_name
from amscr_ros.bringup.process import (
    NODES,
    NodeGroup,
    NodeProcess,
    NodeSpec,
    cpu_seconds,
    node_command,
    param_text,
    stop_all,
)
from amscr_ros.bringup.rig import RigPlan, plan_rig, run_rig
from amscr_ros.bringup.wait import wait_until

__all__ = [
    "MAX_DOMAIN_ID",
    "NODES",
    "BringupError",
    "BringupInputError",
    "NodeGroup",
    "NodeProcess",
    "NodeSpec",
    "RigPlan",
    "WaitTimeout",
    "cpu_seconds",
    "domain_id",
    "node_command",
    "param_text",
    "plan_rig",
    "ros_environment",
    "run_rig",
    "stop_all",
    "validate_name",
    "wait_until",
]
