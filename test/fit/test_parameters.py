"""The parameter registry: names, units, defaults and the refusals of --free."""

from __future__ import annotations

import math

import pytest

from amscr_ros.fit import FitInputError
from amscr_ros.fit.parameters import (
    DEFAULT_FREE,
    PARAMETERS,
    FitPoint,
    initial_point,
    resolve_free,
)
from amscr_ros.rig.robot_config import load_robot


def test_the_issue_names_are_the_defaults() -> None:
    for name in ("lambda", "psi_tip_deg", "field_offset_deg", "camera_offset_deg"):
        assert name in DEFAULT_FREE and name in PARAMETERS


def test_defaults_leave_out_psi_tip_for_the_uniform_robot_and_say_so() -> None:
    free, notes = resolve_free(None, load_robot("conventional"))
    assert "psi_tip_deg" not in free and "lambda" in free
    assert len(notes) == 1 and "uniform" in notes[0]
    free, notes = resolve_free(None, load_robot("linear_optimal"))
    assert free == DEFAULT_FREE and notes == ()


def test_unknown_names_are_refused_with_the_known_ones() -> None:
    with pytest.raises(FitInputError, match=r"unknown parameter\(s\) 'lamda'.*known: lambda"):
        resolve_free(["lamda"], load_robot("conventional"))


def test_psi_tip_of_a_uniform_robot_is_refused() -> None:
    with pytest.raises(FitInputError, match="psi_tip_deg.*uniform.*no tip angle"):
        resolve_free(["lambda", "psi_tip_deg"], load_robot("conventional"))


def test_lambda_with_both_gains_is_refused_as_not_separable() -> None:
    with pytest.raises(FitInputError, match="not separable"):
        resolve_free(["lambda", "gain_x", "gain_y"], load_robot("conventional"))
    free, _ = resolve_free(["gain_x", "lambda"], load_robot("conventional"))
    assert free == ("lambda", "gain_x")  # registry order


def test_empty_free_is_refused() -> None:
    with pytest.raises(FitInputError, match="at least one"):
        resolve_free([], load_robot("conventional"))


def test_points_convert_units_at_the_edges() -> None:
    robot = load_robot("linear_optimal")
    point = initial_point(robot)
    assert point.lam == pytest.approx(robot.lam)
    shown = point.as_dict()
    assert shown["psi_tip_deg"] == pytest.approx(102.4)
    moved = point.with_values({"field_offset_deg": math.radians(2.0), "n": 12.4})
    assert moved.as_dict()["field_offset_deg"] == pytest.approx(2.0) and moved.n == 12
    assert FitPoint(lam=1.0).value("gain_x") == 1.0


def test_held_values_are_checked() -> None:
    from amscr_ros.fit.parameters import resolve_fixed

    robot = load_robot("linear_optimal")
    held = resolve_fixed([("field_offset_deg", 1.5)], ["lambda"], robot)
    assert held["field_offset_deg"] == pytest.approx(math.radians(1.5))
    with pytest.raises(FitInputError, match="also free"):
        resolve_fixed([("lambda", 4.0)], ["lambda"], robot)
    with pytest.raises(FitInputError, match="unknown parameter 'tilt'"):
        resolve_fixed([("tilt", 1.0)], [], robot)
    with pytest.raises(FitInputError, match="allowed range"):
        resolve_fixed([("gain_x", 9.0)], [], robot)
    with pytest.raises(FitInputError, match="no tip angle"):
        resolve_fixed([("psi_tip_deg", 90.0)], [], load_robot("conventional"))
