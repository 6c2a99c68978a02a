"""Centreline reconstructions: polyline and the smooth drawing curve."""

from __future__ import annotations

import numpy as np
import pytest

from amscr_ros.model import Pattern, Robot, equilibrium


@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
def test_smooth_shape_ends_along_the_tip_angle_and_has_the_right_length(
    discretization: str,
) -> None:
    robot = Robot(discretization=discretization, pattern=Pattern("linear", 1.2))
    th = equilibrium(robot, 2.4).theta
    pts = robot.smooth_shape(th, samples=2001)
    seg = np.diff(pts, axis=0)
    assert np.sum(np.hypot(seg[:, 0], seg[:, 1])) == pytest.approx(
        robot.params.free_length_m, rel=1e-6
    )
    end = seg[-1] / np.hypot(*seg[-1])
    # the last chord of 2000 is within half a sub-interval of the tip tangent
    assert np.arctan2(-end[0], end[1]) == pytest.approx(th[-1], abs=1e-4)
    # it stays close to the polyline of the same angles (within a fraction of a segment)
    poly = robot.shape(th)
    assert np.hypot(*(pts[-1] - poly[-1])) < 0.2 * robot.params.free_length_m / robot.n


def test_smooth_shape_of_a_constant_curvature_profile_is_an_arc() -> None:
    robot = Robot(n=50, discretization="trapezoid")
    kappa = 2.0  # rad over the length
    th = kappa * robot.s_nodes
    pts = robot.smooth_shape(th, samples=4001)
    length = robot.params.free_length_m
    radius = length / kappa
    centre = np.array([-radius, 0.0])  # bends to the left (positive angles)
    np.testing.assert_allclose(np.hypot(*(pts - centre).T), radius, rtol=0, atol=1e-9)
