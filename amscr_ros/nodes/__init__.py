"""The rclpy adapters of amscr_ros: one module per node, and what they share.

The public surface; import from here (``from amscr_ros.nodes import CoilDriverNode,
run_node, declare_parameters``), not from the modules below:

- the nodes: :class:`CoilDriverNode`, :class:`RigSimNode`, :class:`CameraNode`,
  :class:`TrackerNode`,
  :class:`PredictorNode`, :class:`RecorderNode`, :class:`SweepNode`, and each node
  module's parameter specs (``amscr_ros.nodes.coil_driver.SPECS``...);
- running a node: :func:`run_node` (``main()`` of every node: exit codes, signals,
  ``close()``), :data:`NODES`, :func:`check_arguments`, :class:`ArgumentError`;
- parameters from specs (:mod:`amscr_ros.params`): :func:`declare_parameters`,
  :func:`initial_value`, :func:`descriptor`.

The names are loaded on first use (PEP 562): ``import amscr_ros.nodes`` imports neither
rclpy nor a node, so ``python -m amscr_ros.nodes NAME`` and the console scripts can
handle Ctrl-C before the heavy imports (:mod:`amscr_ros.nodes.entry`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from amscr_ros.lazy import lazy_exports

if TYPE_CHECKING:
    from amscr_ros.nodes.camera import CameraNode
    from amscr_ros.nodes.coil_driver import CoilDriverNode
    from amscr_ros.nodes.common import run_node
    from amscr_ros.nodes.entry import NODES, ArgumentError, check_arguments
    from amscr_ros.nodes.params import declare_parameters, descriptor, initial_value
    from amscr_ros.nodes.predictor import PredictorNode
    from amscr_ros.nodes.recorder import RecorderNode
    from amscr_ros.nodes.rig_sim import RigSimNode
    from amscr_ros.nodes.sweep import SweepNode
    from amscr_ros.nodes.tracker import TrackerNode

_EXPORTS: dict[str, str] = {
    "CoilDriverNode": "coil_driver",
    "RigSimNode": "rig_sim",
    "CameraNode": "camera",
    "TrackerNode": "tracker",
    "PredictorNode": "predictor",
    "RecorderNode": "recorder",
    "SweepNode": "sweep",
    "run_node": "common",
    "NODES": "entry",
    "ArgumentError": "entry",
    "check_arguments": "entry",
    "declare_parameters": "params",
    "descriptor": "params",
    "initial_value": "params",
}
"""Public name -> the module of this package that defines it."""

__all__ = [
    "NODES",
    "ArgumentError",
    "CameraNode",
    "CoilDriverNode",
    "PredictorNode",
    "RecorderNode",
    "RigSimNode",
    "SweepNode",
    "TrackerNode",
    "check_arguments",
    "declare_parameters",
    "descriptor",
    "initial_value",
    "run_node",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals(), __all__)
