"""Shared runs of the fit tests: simulated rig runs with known errors, and their truth.

Runs come from :func:`amscr_ros.fit.simulate_run` (the nodes' core pieces in simulated
time, no ROS). The known errors (:data:`ERRORS`): Lambda 3 % above the configured robot's,
psi_tip 6 deg below it (linear pattern), the coil frame rotated by 1.5 deg, the camera
rolled by -1 deg. ``truth`` measurements (the true tip angle + 0.3 deg Gaussian noise)
keep the runs cheap; one run goes through the camera renderer and the tracker. Rates
are the nodes' defaults halved (25 fps, plant 50 Hz, driver 100 Hz, sweep 50 Hz): the
frames then fall on plant updates, so the true delay is 0.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from amscr_ros.fit import (
    FitPoint,
    RunData,
    SimOptions,
    prepare_run,
    scene_with,
    simulate_run,
    truth_of,
)
from amscr_ros.model import Pattern, Robot
from amscr_ros.rig.experiment import load_experiment
from amscr_ros.rig.robot_config import load_robot


@dataclass(frozen=True)
class Tolerances:
    """Every tolerance of test/fit in one place."""

    derivative_rel: float = 1e-4  # analytic vs finite-difference derivatives, relative
    derivative_abs: float = 1e-6  # ... and absolute (rad per unit)
    lambda_rel: float = 0.005  # issue 10: Lambda within 0.5 % on the identification sweep
    coverage_min: int = 5  # intervals cover the truth in at least 5 of 6 seeds
    bootstrap_ratio: tuple[float, float] = (0.6, 1.6)  # linear vs refitted bootstrap widths


TOL = Tolerances()

ERRORS = {
    "lambda_factor": 1.03,
    "psi_tip_offset_deg": -6.0,
    "rotation_deg": 1.5,
    "camera_roll_deg": -1.0,
    "noise_deg": 0.3,
}
FAST = {"fps": 25.0, "plant_rate_hz": 50.0, "driver_rate_hz": 100.0, "sweep_rate_hz": 50.0}


@dataclass(frozen=True)
class KnownRun:
    """A simulated run and what a perfect fit finds."""

    data: RunData
    run: Any
    truth: FitPoint
    configured: Robot
    true_robot: Robot
    scene: Any
    options: SimOptions


def true_robot_of(configured: Robot) -> Robot:
    """The configured robot with the known errors of Lambda and psi_tip."""
    pattern = configured.pattern
    if pattern.name != "uniform":
        pattern = Pattern(
            pattern.name, pattern.tip_rad + math.radians(ERRORS["psi_tip_offset_deg"])
        )
    params = configured.params.with_lambda(configured.lam * ERRORS["lambda_factor"])
    return configured.with_(params=params, pattern=pattern)


@functools.cache
def known_run(
    robot: str = "linear_optimal",
    experiment: str = "identification_short",
    *,
    seed: int = 0,
    measurement: str = "truth",
    gain_error: tuple[float, float] = (0.0, 0.0),
    relaxation_s: float = 0.0,
    n: int | None = None,
    fast: bool = True,
) -> KnownRun:
    """Simulate (once per argument set and session) a run with the known errors."""
    configured = load_robot(robot)
    true_robot = true_robot_of(configured)
    if n is not None:
        true_robot = true_robot.with_(n=n)
    effects: dict[str, Any] = {
        "coils": {
            "calibration_mismatch": {
                "gain_error": [gain_error[0], gain_error[1], 0.0],
                "rotation_z_rad": math.radians(ERRORS["rotation_deg"]),
            }
        }
    }
    if relaxation_s:
        effects["robot"] = {"relaxation": {"tau_s": relaxation_s}}
    scene = scene_with({"seed": seed}, **effects)
    options = SimOptions(
        measurement=measurement,
        noise_deg=ERRORS["noise_deg"],
        camera_roll_rad=math.radians(ERRORS["camera_roll_deg"]),
        seed=seed,
        **(FAST if fast else {}),
    )
    run = simulate_run(true_robot, load_experiment(experiment), scene=scene, options=options)
    return KnownRun(
        prepare_run(run, metadata={}),
        run,
        truth_of(true_robot, scene=scene, options=options),
        configured,
        true_robot,
        scene,
        options,
    )


@pytest.fixture(scope="session")
def tol() -> Tolerances:
    """The tolerances of test/fit."""
    return TOL


@pytest.fixture(scope="session")
def make_run() -> Any:
    """:func:`known_run`: a simulated run with the known errors (cached per arguments)."""
    return known_run


@pytest.fixture(scope="session")
def linear_run() -> KnownRun:
    """The linear-pattern robot on the short identification sweep (truth + noise)."""
    return known_run()


@pytest.fixture(scope="session")
def linear_fit(linear_run: KnownRun) -> Any:
    """The default fit of :func:`linear_run` (shared: a fit takes seconds)."""
    from amscr_ros.fit import fit_runs

    return fit_runs([linear_run.data], linear_run.configured)


@pytest.fixture(scope="session")
def conventional_run() -> KnownRun:
    """The conventional robot on the short sweep (truth + noise)."""
    return known_run("conventional", "short_sweep")


@pytest.fixture(scope="session")
def sim_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bag of the conventional robot on the short sweep (truth + noise), with metadata."""
    configured = load_robot("conventional")
    true_robot = true_robot_of(configured)
    scene = scene_with(
        {"seed": 3},
        coils={"calibration_mismatch": {"rotation_z_rad": math.radians(ERRORS["rotation_deg"])}},
    )
    options = SimOptions(
        measurement="truth",
        noise_deg=ERRORS["noise_deg"],
        camera_roll_rad=math.radians(ERRORS["camera_roll_deg"]),
        seed=3,
        **FAST,
    )
    path = tmp_path_factory.mktemp("fitbags") / "conventional_short"
    simulate_run(
        true_robot,
        load_experiment("short_sweep"),
        scene=scene,
        options=options,
        configured_robot=configured,
        bag=path,
    )
    return path
