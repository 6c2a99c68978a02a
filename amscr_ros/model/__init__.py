"""The physics of asymmetrically magnetized soft continuum robots (numpy/scipy only).

Conventions (model.md): planar, clamp at the origin, the straight robot along +y; every
angle from +y, counter-clockwise positive; H = |H| (-sin phi, cos phi, 0); SI units.
"""

from __future__ import annotations

from amscr_ros.model import accel
from amscr_ros.model.continuation import BranchEvent, ContinuationOptions, advance, follow
from amscr_ros.model.design import (
    Calibration,
    Mold,
    TipScan,
    calibrate,
    compare_patterns,
    mold,
    scan_tip_angle,
)
from amscr_ros.model.discretization import DISCRETIZATIONS, shape_points
from amscr_ros.model.errors import ModelError, ModelInputError
from amscr_ros.model.maps import EnergyMap, convexity_limit, energy_map, grid_deg
from amscr_ros.model.patterns import PATTERN_NAMES, Pattern
from amscr_ros.model.response import (
    BranchFollower,
    Equilibrium,
    Response,
    Snap,
    equilibrium,
    respond,
    sweep_path,
)
from amscr_ros.model.robot import MU0, Robot, RobotParams
from amscr_ros.model.workspace import Workspace, WorkspaceBatch, workspace, workspace_batch

__all__ = [
    "BranchEvent",
    "BranchFollower",
    "Calibration",
    "ContinuationOptions",
    "DISCRETIZATIONS",
    "EnergyMap",
    "Equilibrium",
    "ModelError",
    "ModelInputError",
    "Mold",
    "MU0",
    "PATTERN_NAMES",
    "Pattern",
    "Response",
    "Robot",
    "RobotParams",
    "Snap",
    "TipScan",
    "Workspace",
    "WorkspaceBatch",
    "accel",
    "advance",
    "calibrate",
    "compare_patterns",
    "convexity_limit",
    "energy_map",
    "equilibrium",
    "follow",
    "grid_deg",
    "mold",
    "respond",
    "scan_tip_angle",
    "shape_points",
    "sweep_path",
    "workspace",
    "workspace_batch",
]
