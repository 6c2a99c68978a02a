"""Robot files: loading, validation, and the shipped robots' claims."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from amscr_ros.model import Robot, scan_tip_angle, workspace
from amscr_ros.rig.robot_config import RobotConfigError, known_robots, load_robot


def test_shipped_robots_load() -> None:
    assert {"conventional", "linear_optimal"} <= set(known_robots())
    conv = load_robot("conventional")
    assert conv.lam == pytest.approx(Robot().lam, rel=1e-12)
    assert conv.pattern.name == "uniform" and conv.n == 10 and conv.discretization == "paper"


def test_linear_optimal_is_the_optimum_of_the_scan() -> None:
    """The file's psi_tip is the best of the 0.1 deg grid (checked on a window around it)."""
    robot = load_robot("linear_optimal")
    tip = robot.pattern.tip_rad
    window = tip + np.radians(np.arange(-3.0, 3.05, 0.1))
    scan = scan_tip_angle(robot.with_(pattern=robot.pattern.__class__()), window, pattern="linear")
    assert scan.optimal_tip == pytest.approx(tip, abs=1e-9)
    assert (
        np.degrees(workspace(robot).max_minus)
        < np.degrees(workspace(load_robot("conventional")).max_minus) - 10
    )


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("pattern: {name: spiral}\n", "unknown pattern 'spiral'"),
        ("n: 0\n", "n (segments)"),
        ("params: {youngs_modulus_pa: fast}\n", "params.youngs_modulus_pa must be a number"),
        ("params: {speed: 3}\n", "unknown params ['speed']"),
        ("colour: red\n", "unknown key(s) ['colour']"),
        ("pattern: [1, 2]\n", "pattern must be a mapping"),
        ("n: [\n", "YAML syntax error at line 2, column 1"),
    ],
)
def test_bad_robot_files(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(RobotConfigError) as info:
        load_robot(path)
    assert needle in str(info.value) and str(path) in str(info.value)


def test_unknown_robot_lists_known() -> None:
    with pytest.raises(RobotConfigError, match="known: .*conventional"):
        load_robot("nope")
