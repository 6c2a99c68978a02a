"""The one home that starts and supervises the node processes of the amscr_ros graph.

Used by the ``amscr rig`` bring-up, the benchmarks and the tests (no ad-hoc ``Popen`` of
nodes elsewhere). ROS-free: it builds command lines and environments, starts processes,
waits on conditions, notices a node that dies and stops nodes (SIGINT, then SIGTERM and
SIGKILL after a grace period). What needs rclpy (lifecycle calls, watching topics) lives
in :mod:`amscr_ros.nodes` and is imported only when used.

Modules: :mod:`~amscr_ros.bringup.wait` (conditions with time-outs),
:mod:`~amscr_ros.bringup.errors`.
"""

from __future__ import annotations

from amscr_ros.bringup.errors import BringupError, BringupInputError, WaitTimeout
from amscr_ros.bringup.wait import wait_until

__all__ = ["BringupError", "BringupInputError", "WaitTimeout", "wait_until"]
