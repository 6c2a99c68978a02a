"""Hard cases of model.md.

The pitchfork at phi = pi, folds, extreme Lambda and n, phi far beyond +-360 deg, long
sweeps.
"""

from __future__ import annotations

import numpy as np
import pytest

from amscr_ros.model import Pattern, Robot, equilibrium, respond, sweep_path
from amscr_ros.model.continuum import buckling_lambda

REFERENCE_SWEEP_DEG = [0, 360, -360, 0]


# --- phi exactly 180 deg from the straight state -------------------------------------


@pytest.mark.parametrize("phi0", [np.pi, -np.pi, 3 * np.pi])
def test_ramp_at_phi_pi_chooses_the_positive_buckled_branch(
    phi0: float, robot: Robot, tol, ref
) -> None:
    """respond() starts straight and ramps the field up at phi = 180 deg: a pitchfork."""
    phis = phi0 + np.radians(np.linspace(0.0, 20.0, 41))
    res = respond(robot, phis)
    assert res.stable.all()
    assert res.tip_rad[0] > 0.5  # buckled, toward a positive tip angle
    for k in range(phis.size):
        assert ref.min_eig(res.theta[k], phis[k], robot) > 0  # never the straight saddle
    assert ref.relative_gradient(res.theta, phis, robot).max() < tol.gradient_rel
    assert any(ev.kind == "bifurcation" for ev in res.events)
    first = res.events[0]  # the ramp left the straight state at the buckling threshold
    assert (
        first.kind == "bifurcation" and abs(first.tip_before_rad) < tol.fold_tip
    )  # straight, near-singular H
    assert first.lam == pytest.approx(buckling_lambda(robot), rel=tol.bifurcation_lam_rel)
    assert res.snaps == ()  # a pitchfork, not a fold: the robot moves on continuously
    again = respond(robot, phis)
    np.testing.assert_array_equal(again.theta, res.theta)
    # the same posture as the relaxation from straight at phi = pi
    np.testing.assert_allclose(
        res.theta[0], equilibrium(robot, np.pi).theta, rtol=0, atol=tol.round_off
    )


@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
@pytest.mark.parametrize("n", [1, 2, 5, 10, 20])
def test_ramp_at_phi_pi_is_positive_for_every_robot(n: int, discretization: str, tol, ref) -> None:
    for lam in (3.0, 4.286, 6.0, 10.0, 30.0):
        robot = ref.robot_lam(lam, n=n, discretization=discretization)
        res = respond(robot, [np.pi])
        assert res.stable[0] and res.tip_rad[0] > 0, lam
        assert ref.min_eig(res.theta[0], np.pi, robot) > 0
        assert [ev.kind for ev in res.events] == ["bifurcation"], lam
        lam_c = buckling_lambda(Robot(n=n, discretization=discretization))
        assert res.events[0].lam == pytest.approx(lam_c, rel=tol.bifurcation_lam_rel)
        np.testing.assert_allclose(
            res.theta[0], equilibrium(robot, np.pi).theta, rtol=0, atol=tol.round_off
        )


# --- folds -----------------------------------------------------------------------------

FOLD_ROBOTS = [
    Robot(),
    Robot(pattern=Pattern("linear", float(np.radians(90)))),
    Robot(pattern=Pattern("square", float(np.radians(150))), n=14, discretization="trapezoid"),
]


@pytest.mark.parametrize("robot_", FOLD_ROBOTS, ids=["uniform", "linear90", "square150-trap"])
def test_snap_phi_matches_the_fold_of_the_extended_system(robot_: Robot, tol, ref) -> None:
    phis = sweep_path(REFERENCE_SWEEP_DEG, 0.5)
    res = respond(robot_, phis)
    assert len(res.snaps) == 4
    for snap in res.snaps:
        k = snap.segment  # the last waypoint before the snap: a stable state of the old branch
        assert ref.min_eig(res.theta[k], phis[k], robot_) > 0
        phi_f, theta_f, resid = ref.fold(robot_, res.theta[k], phis[k])
        assert resid < tol.fold_residual
        assert min(abs(phi_f - phis[k]), abs(phi_f - phis[k + 1])) <= abs(phis[k + 1] - phis[k])
        assert abs(snap.phi_rad - phi_f) < tol.fold_phi
        assert abs(snap.tip_before_rad - theta_f[-1]) < tol.fold_tip
        assert abs(snap.tip_after_rad - snap.tip_before_rad) > np.radians(30)


def test_sweeps_ending_next_to_a_fold(robot: Robot, tol, ref) -> None:
    """1e-4 rad before the fold: no snap; 1e-4 rad after: exactly one."""
    phis = sweep_path(REFERENCE_SWEEP_DEG, 0.5)
    full = respond(robot, phis)
    for snap in full.snaps:
        k = snap.segment
        phi_f, _, _ = ref.fold(robot, full.theta[k], phis[k])
        direction = np.sign(phis[k + 1] - phis[k])
        earlier = len([s for s in full.snaps if s.segment < k])
        before = respond(robot, np.append(phis[: k + 1], phi_f - direction * tol.fold_offset))
        after = respond(robot, np.append(phis[: k + 1], phi_f + direction * tol.fold_offset))
        assert len(before.snaps) == earlier
        assert len(after.snaps) == earlier + 1
        assert before.stable.all() and after.stable.all()
        # just before the fold the branch is nearly critical, just after it is left
        assert 0 < ref.min_eig(before.theta[-1], before.phi_rad[-1], robot) < tol.near_fold_margin
        assert abs(after.tip_rad[-1] - snap.tip_after_rad) < np.radians(1)


# --- extreme Lambda --------------------------------------------------------------------


@pytest.mark.parametrize("lam", [1e-6, 1e-3, 1.0, 4.286, 100.0, 1e4])
@pytest.mark.parametrize("n", [1, 10, 100])
def test_lambda_from_1e_minus_6_to_1e4(lam: float, n: int, tol, ref) -> None:
    robot = ref.robot_lam(lam, pattern=Pattern("linear", 1.2), n=n)
    for phi in (0.3, 2.0, -2.5, np.pi):
        eq = equilibrium(robot, phi)
        assert eq.stable and eq.converged, (phi, eq.message)
        assert np.all(np.isfinite(eq.theta))
        assert ref.relative_gradient(eq.theta, phi, robot)[0] < tol.gradient_rel
        assert ref.min_eig(eq.theta, phi, robot) > 0
    phis = sweep_path([0, 90, -90], 10)
    res = respond(robot, phis)
    assert res.stable.all() and np.all(np.isfinite(res.theta))
    assert ref.relative_gradient(res.theta, phis, robot).max() < tol.gradient_rel
    if lam >= 100:  # the rod aligns with the field; boundary layers of width 1 / sqrt(Lambda)
        np.testing.assert_allclose(
            res.tip_rad, phis - robot.psi[-1], rtol=0, atol=2.0 / np.sqrt(lam)
        )


# --- n from 1 to thousands ---------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 17, 200, 2000])
def test_equilibrium_for_n_from_1_to_2000(n: int, tol, ref) -> None:
    cases = [(Robot(n=n), phi) for phi in (0.5, 2.0, -2.0)]
    cases += [(Robot(pattern=Pattern("linear", 1.0), n=n), phi) for phi in (0.5, 2.0)]
    for robot, phi in cases:
        eq = equilibrium(robot, phi)
        assert eq.stable and eq.converged, eq.message
        assert ref.relative_gradient(eq.theta, phi, robot)[0] < tol.gradient_rel


def test_short_sweep_at_n_2000(tol, ref) -> None:
    robot = Robot(n=2000)
    phis = np.radians([0, 30, 60, 90, 120])
    res = respond(robot, phis)
    assert res.stable.all() and not res.events
    assert ref.relative_gradient(res.theta, phis, robot).max() < tol.gradient_rel
    assert np.all(np.diff(res.tip_rad) > 0)
    # n = 2000 is converged (first order): close to n = 1000
    coarse = respond(Robot(n=1000), phis)
    assert np.abs(coarse.tip_rad - res.tip_rad).max() < tol.first_order_gap


@pytest.mark.parametrize("n", [300, 1000, 2000])
def test_one_snap_per_fold_at_large_n(n: int, tol, ref) -> None:
    """The relaxation after a fold of a long rod reaches the new equilibrium in one go."""
    robot = Robot(n=n)
    phis = sweep_path([0, 250], 5)
    res = respond(robot, phis)
    assert [ev.kind for ev in res.events] == ["snap"]
    assert res.stable.all()
    assert ref.relative_gradient(res.theta, phis, robot).max() < tol.gradient_rel
    # the fold converges in n at first order toward the n = 10 value's neighbourhood
    assert np.radians(200.0) < res.snaps[0].phi_rad < np.radians(204.0)


# --- phi far beyond +-360 deg ------------------------------------------------------------


def test_sweep_to_3600_deg_is_periodic_and_bounded(robot: Robot, tol) -> None:
    phis = sweep_path([0, 3600], 0.5)
    res = respond(robot, phis)
    assert res.stable.all()
    per = 720  # waypoints per turn
    first = int(np.searchsorted(phis, np.radians(360.0) - 1e-12))
    np.testing.assert_allclose(
        res.theta[first + per :], res.theta[first:-per], rtol=0, atol=tol.round_off
    )
    assert np.abs(res.tip_rad).max() < np.pi  # no winding up, no wrap at +-180 deg
    assert len(res.snaps) == 10  # one per turn
    snap_segments = {s.segment for s in res.snaps}
    steps = np.abs(np.diff(res.tip_rad))
    smooth = np.array([k not in snap_segments for k in range(steps.size)])
    assert np.degrees(steps[smooth].max()) < tol.wrap_step_deg
    np.testing.assert_allclose(
        np.diff([s.phi_rad for s in res.snaps]), 2 * np.pi, rtol=0, atol=tol.fold_phi
    )


@pytest.mark.parametrize("turns", [-3000, 1000, 150_000])
def test_far_unwrapped_field_directions(robot: Robot, turns: int, tol) -> None:
    """A history far from 0 (up to ~1e6 rad) is the same as the one shifted back by whole turns."""
    phis = sweep_path([20, 250, -100], 1.0)
    base = respond(robot, phis)
    far = respond(robot, phis + 2 * np.pi * turns)
    # cos/sin of ~1e6 rad lose ~1e-10 rad: allowed 10x round_off there
    atol = tol.round_off * (10 if abs(turns) > 10_000 else 1)
    np.testing.assert_allclose(far.theta, base.theta, rtol=0, atol=atol)
    assert [s.segment for s in far.snaps] == [s.segment for s in base.snaps]


# --- long sweeps -------------------------------------------------------------------------


def test_1e5_step_sweep_back_and_forth_has_no_drift(robot: Robot, tol) -> None:
    """0 -> 250 -> -250 -> 250 -> 0 deg in 0.0125 deg steps (1.2e5 waypoints, 7 snaps).

    Every phi of leg 3 with phi >= 0 and all of leg 4 are on the branch of leg 1 and leg 2
    there.
    """
    step = 0.0125
    phis = sweep_path([0, 250, -250, 250, 0], step)
    k = 20_000  # waypoints per 250 deg
    assert phis.size == 6 * k + 1
    res = respond(robot, phis)
    assert res.stable.all()
    # + 208.5 on leg 1; + 151.5 and - 208.5 on leg 2; - 151.5 and + 208.5 on leg 3;
    # + 151.5 on leg 4
    assert len(res.snaps) == 6
    th, ph = res.theta, res.phi_rad
    leg1 = slice(0, k + 1)  # 0 -> 250
    leg2_top = slice(k, 2 * k + 1)  # 250 -> 0
    leg3_top = slice(4 * k, 5 * k + 1)  # 0 -> 250 (second time)
    leg4 = slice(5 * k, 6 * k + 1)  # 250 -> 0 (second time)
    np.testing.assert_allclose(ph[leg3_top], ph[leg1], rtol=0, atol=tol.exact)
    np.testing.assert_allclose(ph[leg4], ph[leg2_top], rtol=0, atol=tol.exact)
    np.testing.assert_allclose(th[leg3_top], th[leg1], rtol=0, atol=tol.round_off)
    np.testing.assert_allclose(th[leg4], th[leg2_top], rtol=0, atol=tol.round_off)
    # the hysteresis is real: the same phi on different branches differs
    mid = k // 250 * 180  # phi = 180 deg
    assert abs(th[leg1][mid, -1] - th[leg2_top][k - mid, -1]) > 1.0
