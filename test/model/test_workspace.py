"""Workspace: the single and the batched engine agree; symmetry; the tip peaks before the fold."""

from __future__ import annotations

import numpy as np
import pytest

from amscr_ros.model import Pattern, Robot, respond, sweep_path, workspace, workspace_batch
from amscr_ros.model.workspace import refine_extreme

ROBOTS = {
    "uniform": Robot(),
    "linear90": Robot(pattern=Pattern("linear", float(np.radians(90)))),
    "square150": Robot(pattern=Pattern("square", float(np.radians(150)))),
    "sinusoidal-60": Robot(pattern=Pattern("sinusoidal", float(np.radians(-60)))),
    "custom": Robot(pattern=Pattern.custom([0.0, 0.9, -0.4, 1.6])),
}


def test_workspace_and_workspace_batch_agree(tol) -> None:
    robots = list(ROBOTS.values())
    psi = np.stack([r.psi for r in robots])
    batch = workspace_batch(psi, robots[0].weights, robots[0].lam)
    for b, robot in enumerate(robots):
        one = workspace(robot)
        two = batch.member(b)
        for name in ("max_plus", "max_minus", "tip_at_zero"):
            assert getattr(two, name) == pytest.approx(
                getattr(one, name), abs=tol.workspace_agree
            ), name
        for name in ("snap_plus_phi", "snap_minus_phi"):
            assert getattr(two, name) == pytest.approx(
                getattr(one, name), abs=tol.workspace_agree, nan_ok=True
            )
        assert np.isfinite(one.snap_plus_phi) and np.isfinite(one.snap_minus_phi)
    # lock-step batching does not couple members: a member alone gives the same numbers
    alone = workspace_batch(psi[2:3], robots[0].weights, robots[0].lam)
    assert alone.max_minus[0] == pytest.approx(batch.max_minus[2], abs=tol.round_off)
    assert alone.snap_plus_phi[0] == pytest.approx(batch.snap_plus_phi[2], abs=tol.fold_phi)


def test_workspace_of_the_two_discretizations_agree_in_batch(tol) -> None:
    robot = Robot(pattern=Pattern("exponential", 1.4), n=24, discretization="trapezoid")
    one = workspace(robot)
    two = workspace_batch(robot.psi, robot.weights, robot.lam).member(0)
    assert two.max_plus == pytest.approx(one.max_plus, abs=tol.workspace_agree)
    assert two.max_minus == pytest.approx(one.max_minus, abs=tol.workspace_agree)
    assert two.snap_plus_phi == pytest.approx(one.snap_plus_phi, abs=tol.workspace_agree)
    assert two.snap_minus_phi == pytest.approx(one.snap_minus_phi, abs=tol.workspace_agree)


@pytest.mark.parametrize("n", [1, 10, 33])
@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
def test_uniform_robot_is_symmetric(n: int, discretization: str, tol) -> None:
    ws = workspace(Robot(n=n, discretization=discretization))
    assert ws.tip_at_zero == 0.0
    assert ws.max_plus > 0
    assert ws.max_plus == pytest.approx(-ws.max_minus, abs=tol.round_off)
    assert ws.snap_plus_phi == pytest.approx(-ws.snap_minus_phi, abs=tol.fold_phi)
    assert ws.snap_plus_tip == pytest.approx(-ws.snap_minus_tip, abs=tol.fold_tip)
    assert ws.usable == pytest.approx(ws.max_plus, abs=tol.round_off)


def test_tip_peaks_before_the_fold_for_the_default_robot(robot: Robot, tol, ref) -> None:
    ws = workspace(robot)
    assert ws.max_plus > ws.snap_plus_tip + np.radians(10)
    assert ws.max_minus < ws.snap_minus_tip - np.radians(10)
    assert 0 < ws.phi_at_max_plus < ws.snap_plus_phi
    # the + snap is the fold of the branch from phi = 0 (independent extended system)
    path = sweep_path([0, np.degrees(ws.snap_plus_phi) - 0.5], 0.5)
    res = respond(robot, path)
    assert not res.snaps
    phi_f, theta_f, resid = ref.fold(robot, res.theta[-1], path[-1])
    assert resid < tol.fold_residual
    assert abs(phi_f - ws.snap_plus_phi) < tol.fold_phi
    assert abs(theta_f[-1] - ws.snap_plus_tip) < tol.fold_tip


def _dense_max_plus(robot: Robot, snap_phi: float) -> tuple[float, float]:
    """Largest tip angle of a 0.001 deg respond() sweep up to just before the fold."""
    res = respond(robot, sweep_path([0, np.degrees(snap_phi) - 1e-3], 1e-3))
    assert not res.snaps
    k = int(np.argmax(res.tip_rad))
    return float(res.tip_rad[k]), float(res.phi_rad[k])


def test_workspace_extremes_match_a_dense_sweep_at_fine_sampling(robot: Robot, tol) -> None:
    """step_rad = 0.1 deg: the refined extreme equals the dense sweep's maximum."""
    ws = workspace(robot, step_rad=np.radians(0.1))
    top, phi_top = _dense_max_plus(robot, ws.snap_plus_phi)
    assert abs(ws.max_plus - top) < tol.workspace_agree * 1e-2
    assert ws.phi_at_max_plus == pytest.approx(phi_top, abs=np.radians(0.01))


def test_workspace_extreme_at_the_default_step_is_accurate(robot: Robot, tol) -> None:
    ws = workspace(robot)
    top, _ = _dense_max_plus(robot, ws.snap_plus_phi)
    assert abs(ws.max_plus - top) < tol.workspace_agree


@pytest.mark.parametrize("maximum", [True, False])
def test_refine_extreme_recovers_a_parabola_vertex(maximum: bool, tol) -> None:
    rng = np.random.default_rng(3 if maximum else 4)
    for _ in range(20):
        a = rng.uniform(0.1, 5.0) * (-1 if maximum else 1)
        x0, y0 = rng.uniform(-3, 3), rng.uniform(-3, 3)
        x = np.sort(rng.uniform(x0 - 2, x0 + 2, size=9))
        x = np.append(x, x0 + rng.uniform(-0.05, 0.05))  # a sample next to the vertex
        x.sort()
        y = y0 + a * (x - x0) ** 2
        xe, ye = refine_extreme(x, y, maximum=maximum)
        assert xe == pytest.approx(x0, abs=1e-9)
        assert ye == pytest.approx(y0, abs=tol.parabola)
        # in descending order of x too (the - side sweeps phi downward)
        xd, yd = refine_extreme(x[::-1], y[::-1], maximum=maximum)
        assert xd == pytest.approx(x0, abs=1e-9) and yd == pytest.approx(y0, abs=tol.parabola)


def test_refine_extreme_keeps_an_end_sample() -> None:
    x = np.array([0.0, 1.0, 2.0, 3.0])
    y = np.array([0.0, 1.0, 2.0, 3.5])
    assert refine_extreme(x, y, maximum=True) == (3.0, 3.5)
    assert refine_extreme(x, y, maximum=False) == (0.0, 0.0)
