"""The ROS-free simulated rig run: the same Run as its bag, metadata, camera roll."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from amscr_ros.bags.replay import load_run
from amscr_ros.fit import FitInputError, SimOptions, prepare_run, scene_with, simulate_run
from amscr_ros.fit.data import bag_metadata, robot_of_bag, same_robot
from amscr_ros.fit.simulate import mean_plant_lag_s
from amscr_ros.rig.experiment import parse_experiment
from amscr_ros.rig.robot_config import load_robot

TINY = parse_experiment(
    {
        "name": "tiny",
        "steps": [
            {"name": "zero", "set": {"magnitude_a_per_m": 0, "direction_deg": 0}, "dwell_s": 0.4},
            {"name": "on", "set": {"magnitude_a_per_m": 30000}, "dwell_s": 0.3},
            {"name": "turn", "ramp": {"direction_deg": 90}, "rate_deg_per_s": 180},
        ],
    }
)
FAST = SimOptions(
    fps=25.0, plant_rate_hz=50.0, driver_rate_hz=100.0, sweep_rate_hz=50.0, noise_deg=0.2
)


def _options(**kw: object) -> SimOptions:
    return SimOptions(**{**FAST.__dict__, "measurement": "truth", **kw})  # type: ignore[arg-type]


def test_the_bag_reads_back_as_the_run_in_memory(tmp_path: Path) -> None:
    robot = load_robot("conventional")
    memory = simulate_run(robot, TINY, options=_options(seed=4))
    bag = tmp_path / "tiny"
    from_bag = simulate_run(robot, TINY, options=_options(seed=4), bag=bag)
    assert from_bag.n == memory.n > 10
    for name in (
        "t_ns",
        "measured",
        "true",
        "field_magnitude",
        "field_direction",
        "field_t_ns",
        "field_direction_all",
    ):
        np.testing.assert_array_equal(getattr(from_bag, name), getattr(memory, name), err_msg=name)
    assert [e.phase for e in from_bag.events] == [e.phase for e in memory.events]
    assert load_run(bag).n == memory.n


def test_the_bag_names_its_robot(tmp_path: Path) -> None:
    configured = load_robot("linear_optimal")
    bag = tmp_path / "named"
    simulate_run(configured, TINY, options=_options(), bag=bag)
    meta = bag_metadata(bag)
    assert meta["robot"] == "linear_optimal" and "pattern" in meta["robot_yaml"]
    data = prepare_run(load_run(bag))
    named = robot_of_bag(data)
    assert named is not None and same_robot(named, configured) is None
    assert same_robot(named, load_robot("conventional")) is not None


def test_the_field_follows_the_plan_and_the_robot_the_field() -> None:
    run = simulate_run(load_robot("conventional"), TINY, options=_options(noise_deg=0.0))
    mag = np.asarray(run.field_magnitude_all)
    assert mag.max() == pytest.approx(30e3, rel=1e-3)
    assert math.degrees(float(run.field_direction_all[-1])) == pytest.approx(90.0, abs=0.5)
    # a noiseless truth measurement is the plant's tip angle
    np.testing.assert_allclose(run.measured, run.true, atol=1e-12)


def test_the_tracker_sees_the_camera_roll_on_the_straight_rod() -> None:
    """Zero field: the rod is straight, the rolled camera measures the roll."""
    zero = parse_experiment(
        {"name": "zero", "steps": [{"set": {"magnitude_a_per_m": 0}, "dwell_s": 0.4}]}
    )
    roll = math.radians(1.5)
    run = simulate_run(
        load_robot("conventional"),
        zero,
        options=SimOptions(fps=25.0, camera_roll_rad=roll, start_delay_s=0.0, stop_delay_s=0.0),
    )
    assert run.n >= 5
    np.testing.assert_allclose(run.measured, roll, atol=math.radians(0.1))


def test_the_true_delay_is_the_mean_lag_of_the_frames() -> None:
    assert mean_plant_lag_s(SimOptions(fps=25.0, plant_rate_hz=50.0)) == 0.0
    lag = mean_plant_lag_s(SimOptions(fps=30.0, plant_rate_hz=100.0))
    assert 0.0 < lag < 0.01


def test_a_scene_with_known_errors_is_built_from_a_mapping() -> None:
    scene = scene_with({"seed": 2}, coils={"calibration_mismatch": {"rotation_z_rad": 0.01}})
    assert scene.effect("coils", "calibration_mismatch") is not None and scene.seed == 2


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"fps": 0.0}, "fps"),
        ({"measurement": "oracle"}, "measurement"),
        ({"camera_roll_rad": 2.0}, "camera_roll_rad"),
        ({"noise_deg": -1.0}, "noise_deg"),
    ],
)
def test_bad_options_are_refused(kw: dict[str, object], match: str) -> None:
    with pytest.raises(FitInputError, match=match):
        SimOptions(**kw)  # type: ignore[arg-type]
