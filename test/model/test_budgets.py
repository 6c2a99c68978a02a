"""Issue 8 item 5: physical inputs within meaningful bounds, resources budgeted up front."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from amscr_ros.model import (
    BranchFollower,
    ModelInputError,
    Pattern,
    Robot,
    RobotParams,
    calibrate,
    energy_map,
    grid_deg,
    mold,
    respond,
    scan_tip_angle,
    sweep_path,
    workspace,
)
from amscr_ros.model import budget as B
from amscr_ros.model.branches import BranchPredictor, build_table
from amscr_ros.model.robot import MAX_LAMBDA


@pytest.mark.parametrize(
    ("name", "value", "needle"),
    [
        ("width_m", 1e-323, r"width_m must be in \[1e-07, 1\] m"),
        ("thickness_m", 1e-303, "thickness_m must be in"),
        ("youngs_modulus_pa", 1e-320, r"youngs_modulus_pa must be in \[1, 1e\+13\] Pa"),
        ("free_length_m", 0.0, "free_length_m must be in"),
        ("magnetization_a_per_m", 1e-320, "must be 0 or at least 0.001 A/m"),
        ("field_a_per_m", 5e-310, "must be 0 or at least 0.001 A/m"),
        ("magnetization_a_per_m", 2e7, r"must be in \[0, 1e\+07\]"),
    ],
)
def test_subnormal_zero_and_unphysical_parameters_are_refused(
    name: str, value: float, needle: str
) -> None:
    with pytest.raises(ModelInputError, match=needle):
        RobotParams(**{name: value})


def test_parameters_giving_an_unsolvable_lambda_are_refused_naming_them() -> None:
    with pytest.raises(ModelInputError, match=r"give Lambda = M B A L\^2 / \(E I\) = .*E = 1 Pa"):
        RobotParams(youngs_modulus_pa=1.0, magnetization_a_per_m=1e7)


def test_lambda_is_validated_as_given() -> None:
    """Issue 9: Lambda is checked, not the magnetization the user never gave.

    Lambda = 1e4 needs M = 1.06e8 A/m at this geometry.
    """
    params = RobotParams().with_lambda(1e4)
    assert params.lam == pytest.approx(1e4, rel=1e-12)
    assert params.magnetization_a_per_m > 1e7
    assert workspace(Robot(params=params)).max_plus > np.radians(359.0)  # aligns, no snap
    with pytest.raises(ModelInputError, match=r"lambda must be in \[0, 1e\+06\]"):
        RobotParams().with_lambda(2 * MAX_LAMBDA)


def test_an_unmagnetized_rod_stays_straight_everywhere() -> None:
    """M = 0 is a rod without magnetization: Lambda = 0 at every field, it never bends."""
    robot = Robot(params=dataclasses.replace(RobotParams(), magnetization_a_per_m=0.0))
    assert robot.lam == 0.0
    ws = workspace(robot)
    assert ws.max_plus == ws.max_minus == 0.0 and np.isnan(ws.snap_plus_phi)
    res = respond(robot, sweep_path([0, 270, -90], 5.0))
    assert np.all(res.theta == 0.0) and not res.events
    predictor = BranchPredictor(robot, table=build_table(robot))
    for phi, field in [(0.0, 0.0), (1.0, 3e4), (3.0, 3e4), (-2.0, 1e4)]:
        pred = predictor.update(phi, field)
        assert pred.tip_rad == 0.0 and np.all(pred.theta == 0.0)


def test_map_memory_is_estimated_before_allocation() -> None:
    grid = grid_deg(-360.0, 360.0, 0.5, "grid")
    with pytest.raises(ModelInputError, match="energy map of 1441 x 1441 points at n = 20000 "
                       "needs about .* GB of memory, above the budget"):  # fmt: skip
        energy_map(Robot(n=20_000), grid, np.linspace(-np.pi, np.pi, 1441), engine="numpy")


def test_time_is_estimated_before_starting() -> None:
    tips = np.radians(np.arange(0.0, 180.05, 0.1))
    with pytest.raises(ModelInputError, match="psi_tip scan of 1801 workspaces .* would take"):
        scan_tip_angle(Robot(n=20_000), tips)
    with pytest.raises(ModelInputError, match="calibration at n = 20000 .* would take"):
        calibrate(Robot(n=20_000), np.radians(123.0), engine="numpy")
    with pytest.raises(ModelInputError, match="energy map of 1441 x 1441 points .* would take"):
        energy_map(Robot(n=10_000), grid_deg(-360, 360, 0.5, "g"), grid_deg(-360, 360, 0.5, "g"))


def test_budgets_come_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(B.TIME_ENV, "0.001")
    with pytest.raises(ModelInputError, match=r"above the budget of 0.001 s \(\$AMSCR_TIME"):
        workspace(Robot(n=2000))
    monkeypatch.setenv(B.TIME_ENV, "soon")
    with pytest.raises(ModelInputError, match=r"\$AMSCR_TIME_BUDGET_S must be a positive"):
        B.Budget.from_env()
    monkeypatch.delenv(B.TIME_ENV)
    monkeypatch.setenv(B.MEMORY_ENV, "-1")
    with pytest.raises(ModelInputError, match="AMSCR_MEMORY_BUDGET_MB"):
        B.Budget.from_env()


def test_a_scan_runs_in_bounded_memory(monkeypatch: pytest.MonkeyPatch, tol) -> None:
    """With a tiny memory budget the scan goes in pieces and gives the same numbers."""
    robot = Robot()
    tips = np.radians(np.arange(0.0, 181.0, 9.0))
    whole = scan_tip_angle(robot, tips, pattern="square")
    monkeypatch.setenv(B.MEMORY_ENV, "0.02")  # 20 kB: a few robots per piece
    pieces = scan_tip_angle(robot, tips, pattern="square")
    np.testing.assert_allclose(
        pieces.workspaces.max_minus, whole.workspaces.max_minus, rtol=0, atol=tol.exact
    )
    assert pieces.optimal_tip == whole.optimal_tip


def test_sweeps_and_molds_count_before_allocating() -> None:
    with pytest.raises(ModelInputError, match="sweep would have .* waypoints .* at most"):
        sweep_path([0.0, 3.6e6], 1e-4)
    with pytest.raises(ModelInputError, match=r"mold points must be in \[2, 1000000\]"):
        mold(Robot(pattern=Pattern("linear", 1.0)), points=10**9)


def test_a_long_field_move_is_followed_in_pieces(monkeypatch: pytest.MonkeyPatch, tol) -> None:
    from amscr_ros.model import response

    robot = Robot()
    whole = BranchFollower(robot)
    whole.update(0.0, 3e4)
    snaps = whole.update(np.radians(700.0), 3e4)
    monkeypatch.setattr(response, "FOLLOW_PIECE", 7)
    pieces = BranchFollower(robot)
    pieces.update(0.0, 3e4)
    snaps_p = pieces.update(np.radians(700.0), 3e4)
    np.testing.assert_allclose(pieces.theta, whole.theta, rtol=0, atol=tol.round_off)
    assert [s.kind for s in snaps_p] == [s.kind for s in snaps] and pieces.branch == whole.branch
