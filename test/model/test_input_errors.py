"""Non-finite or out-of-range input is rejected with a ModelInputError that names it."""

from __future__ import annotations

import numpy as np
import pytest

from amscr_ros.errors import InputError
from amscr_ros.model import (
    DISCRETIZATIONS,
    PATTERN_NAMES,
    BranchFollower,
    ModelInputError,
    Pattern,
    Robot,
    RobotParams,
    energy_map,
    equilibrium,
    grid_deg,
    respond,
    sweep_path,
    workspace,
)


def test_error_class_hierarchy() -> None:
    assert issubclass(ModelInputError, InputError) and issubclass(ModelInputError, ValueError)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_phi(robot: Robot, bad: float) -> None:
    with pytest.raises(ModelInputError, match="phi"):
        respond(robot, [0.0, bad])
    with pytest.raises(ModelInputError, match="phi"):
        equilibrium(robot, bad)
    with pytest.raises(ModelInputError, match="phi"):
        BranchFollower(robot).update(bad, 3e4)
    with pytest.raises(ModelInputError, match="phi"):
        sweep_path([0.0, bad])


def test_phi_out_of_range(robot: Robot) -> None:
    with pytest.raises(ModelInputError, match=r"phi \(rad\) must be within"):
        respond(robot, [0.0, 2e6])
    with pytest.raises(ModelInputError, match="phi"):
        respond(robot, [])


@pytest.mark.parametrize("bad", [-1.0, np.nan, np.inf, 1e9])
def test_bad_field_magnitude(robot: Robot, bad: float) -> None:
    with pytest.raises(ModelInputError, match="field magnitude"):
        respond(robot, [0.0, 1.0], bad)
    with pytest.raises(ModelInputError, match="field magnitude"):
        equilibrium(robot, 1.0, magnitude_a_per_m=bad)
    with pytest.raises(ModelInputError, match="field magnitude"):
        BranchFollower(robot).update(1.0, bad)


def test_negative_magnitude_message_gives_the_value(robot: Robot) -> None:
    with pytest.raises(ModelInputError, match=r"field magnitude \(A/m\) must be >= 0, got -5"):
        respond(robot, [0.0], -5.0)


@pytest.mark.parametrize("n", [0, -3, 20_001, 100_000, 2.5, "10", True])
def test_bad_number_of_segments(n: object) -> None:
    with pytest.raises(ModelInputError, match=r"n \(segments\)"):
        Robot(n=n)  # type: ignore[arg-type]


def test_unknown_pattern_lists_the_known_ones() -> None:
    with pytest.raises(ModelInputError, match="unknown pattern 'spiral'") as info:
        Pattern("spiral")
    for name in PATTERN_NAMES:
        assert name in str(info.value)


def test_unknown_discretization_lists_the_known_ones() -> None:
    with pytest.raises(ModelInputError, match="unknown discretization 'spectral'") as info:
        Robot(discretization="spectral")
    for name in DISCRETIZATIONS:
        assert name in str(info.value)


@pytest.mark.parametrize("samples", [[1.0], [], [0.0, np.nan], [0.0, np.inf, 1.0], ["a", "b"]])
def test_bad_custom_samples(samples: list) -> None:
    with pytest.raises(ModelInputError, match="custom pattern samples"):
        Pattern("custom", 0.0, tuple(samples))
    if samples and not isinstance(samples[0], str):
        with pytest.raises(ModelInputError, match="custom pattern samples"):
            Pattern.custom(samples)


def test_samples_given_to_a_named_pattern() -> None:
    with pytest.raises(ModelInputError, match="takes no samples"):
        Pattern("linear", 1.0, (0.0, 1.0))


@pytest.mark.parametrize("field", ["tip_rad", "offset_rad"])
def test_bad_pattern_angles(field: str) -> None:
    with pytest.raises(
        ModelInputError, match=field.replace("_rad", "").replace("tip", "tip angle")
    ):
        Pattern("linear", **{field: np.nan})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("magnetization_a_per_m", -1.0),
        ("youngs_modulus_pa", 0.0),
        ("free_length_m", np.nan),
        ("field_a_per_m", -2.0),
        ("thickness_m", np.inf),
    ],
)
def test_bad_robot_parameters(name: str, value: float) -> None:
    with pytest.raises(ModelInputError, match=name):
        RobotParams(**{name: value})


def test_negative_lambda() -> None:
    with pytest.raises(ModelInputError, match="lambda"):
        Robot.from_lambda(-1.0)


@pytest.mark.parametrize("axis", ["phi", "tip"])
@pytest.mark.parametrize(
    "grid", [[0.0, 2.0, 1.0], [0.0, 1.0, 1.0], [0.0, 1.0], [0.0, np.nan, 1.0]]
)
def test_map_grids_must_increase(robot: Robot, axis: str, grid: list) -> None:
    good = np.linspace(-1, 1, 5)
    args = (grid, good) if axis == "phi" else (good, grid)
    name = "map phi" if axis == "phi" else "map tip angle"
    with pytest.raises(ModelInputError, match=name):
        energy_map(robot, *args)


def test_grid_deg_validation() -> None:
    with pytest.raises(ModelInputError, match="phi step"):
        grid_deg(0, 10, 0, "phi")
    with pytest.raises(ModelInputError, match="phi range"):
        grid_deg(10, 0, 1, "phi")
    with pytest.raises(ModelInputError, match="phi low"):
        grid_deg(np.nan, 0, 1, "phi")
    np.testing.assert_allclose(grid_deg(-10, 10, 5, "phi"), np.radians([-10, -5, 0, 5, 10]))


def test_theta0_of_the_wrong_size_or_not_finite(robot: Robot) -> None:
    with pytest.raises(ModelInputError, match="theta0"):
        equilibrium(robot, 1.0, theta0=np.zeros(robot.n + 1))
    with pytest.raises(ModelInputError, match="theta0"):
        equilibrium(robot, 1.0, theta0=np.full(robot.n, np.nan))


def test_workspace_options(robot: Robot) -> None:
    with pytest.raises(ModelInputError, match="phi step"):
        workspace(robot, step_rad=0.0)
    with pytest.raises(ModelInputError, match="phi limit"):
        workspace(robot, phi_limit_rad=np.inf)


def test_design_inputs(robot: Robot) -> None:
    from amscr_ros.model import calibrate, mold, scan_tip_angle

    with pytest.raises(ModelInputError, match="mold span"):
        mold(robot, span="half")
    with pytest.raises(ModelInputError, match="pattern for a psi_tip scan"):
        scan_tip_angle(robot, [0.5], pattern="uniform")
    with pytest.raises(ModelInputError, match="psi_tip"):
        scan_tip_angle(robot, [np.nan])
    with pytest.raises(ModelInputError, match="target tip angle"):
        calibrate(robot, np.nan)
    with pytest.raises(ModelInputError, match="target tip angle"):
        calibrate(robot, np.radians(123.0), lam_bracket=(0.05, 0.1))
