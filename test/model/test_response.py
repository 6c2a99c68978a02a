"""Response to field histories: BranchFollower = respond(), solver-work caps, history effects."""

from __future__ import annotations

import numpy as np
import pytest

from amscr_ros.model import BranchFollower, Pattern, Robot, respond, sweep_path

REFERENCE_SWEEP_DEG = [0, 360, -360, 0]


@pytest.mark.parametrize(
    "robot_",
    [Robot(), Robot(pattern=Pattern("linear", float(np.radians(90))))],
    ids=["uniform", "linear90"],
)
def test_branch_follower_one_update_at_a_time_equals_respond(robot_: Robot, tol) -> None:
    phis = sweep_path(REFERENCE_SWEEP_DEG, 0.5)
    res = respond(robot_, phis)
    follower = BranchFollower(robot_)
    field = robot_.params.field_a_per_m
    tips, snaps = [], []
    for phi in phis:
        snaps.extend(follower.update(phi, field))
        tips.append(follower.tip_rad)
    np.testing.assert_allclose(tips, res.tip_rad, rtol=0, atol=tol.round_off)
    np.testing.assert_allclose(follower.theta, res.theta[-1], rtol=0, atol=tol.round_off)
    assert len(res.snaps) == 4
    assert [s.kind for s in snaps] == [s.kind for s in res.events]
    for a, b in zip(snaps, res.events, strict=True):
        assert a.phi_rad == pytest.approx(b.phi_rad, abs=tol.fold_phi)
        assert a.tip_before_rad == pytest.approx(b.tip_before_rad, abs=tol.round_off)
        assert a.tip_after_rad == pytest.approx(b.tip_after_rad, abs=tol.round_off)
    assert follower.branch == res.branch[-1]
    assert follower.margin > 0
    assert follower.magnitude_a_per_m == pytest.approx(field)


def test_branch_follower_ramps_and_resets(robot: Robot, tol) -> None:
    f = BranchFollower(robot)
    assert f.tip_rad == 0.0 and f.magnitude_a_per_m == 0.0
    # no field yet: the direction is irrelevant, and the first update ramps at the new direction
    f.update(np.radians(120.0), robot.params.field_a_per_m)
    ramped = respond(robot, [np.radians(120.0)])
    np.testing.assert_allclose(f.theta, ramped.theta[0], rtol=0, atol=tol.round_off)
    assert f.update(np.radians(120.0), robot.params.field_a_per_m) == ()
    f.reset()
    assert np.all(f.theta == 0.0) and f.phi_rad == 0.0 and f.lam == 0.0 and f.branch == 0
    # a field change of magnitude and direction together (a straight line in (phi, Lambda))
    f.update(0.0, robot.params.field_a_per_m / 2)
    f.update(np.radians(90.0), robot.params.field_a_per_m)
    assert f.margin > 0 and 0 < f.tip_rad < np.radians(90.0)


def test_reference_sweep_solver_work_is_capped(robot: Robot, tol) -> None:
    """Work cap (like scipy's nfev < 40): 0 -> 360 -> -360 -> 0 deg in 0.5 deg steps.

    Batched corrector calls of the numpy engine; the compiled march's Newton iterations per
    waypoint are capped in test_engines.py.
    """
    phis = sweep_path(REFERENCE_SWEEP_DEG, 0.5)
    assert phis.size == 2881
    res = respond(robot, phis, engine="numpy")
    assert res.stable.all() and len(res.snaps) == 4
    assert 0 < res.solves < tol.reference_sweep_solves


def test_hysteresis_same_phi_two_postures(robot: Robot, tol) -> None:
    """model.md: the response depends on history; the loop is closed (back at 0 deg, straight)."""
    phis = sweep_path(REFERENCE_SWEEP_DEG, 0.5)
    res = respond(robot, phis)
    at_180 = np.flatnonzero(np.isclose(phis, np.pi))
    tips = res.tip_rad[at_180]
    assert tips.size == 2 and tips.max() > 1.5 and tips.min() < -1.5
    assert np.abs(res.theta[-1]).max() < tol.exact
    # snaps alternate in sign and the loop is symmetric
    snaps = res.snaps
    np.testing.assert_allclose(
        [s.phi_rad for s in snaps][:2], [-s.phi_rad for s in snaps][2:], rtol=0, atol=tol.fold_phi
    )
    assert res.branch[-1] == len(res.events)


def test_response_accessors(linear90: Robot, tol) -> None:
    phis = np.radians([10.0, 50.0, 90.0])
    res = respond(linear90, phis)
    assert res.tip_rad.shape == (3,) and res.shapes().shape == (3, linear90.n + 1, 2)
    assert np.all(res.margins() > 0)
    np.testing.assert_allclose(res.magnitude_a_per_m, linear90.params.field_a_per_m, rtol=1e-12)
    pts = res.shapes()
    # a segment of the paper rod has length L / n, the clamp is the origin and straight is +y
    seg = np.linalg.norm(np.diff(pts, axis=1), axis=-1)
    np.testing.assert_allclose(seg, linear90.params.free_length_m / linear90.n, rtol=1e-12)
    assert np.all(pts[:, 0] == 0.0)
    straight = linear90.shape(np.zeros(linear90.n))
    np.testing.assert_allclose(straight[-1], [0.0, linear90.params.free_length_m], atol=1e-15)
    # counter-clockwise positive: a positive angle bends the robot to the left (-x)
    assert linear90.shape(np.full(linear90.n, 0.3))[-1, 0] < 0
