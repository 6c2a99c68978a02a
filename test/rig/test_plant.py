"""Simulated robot plant.

The ideal plant is the model's response; each robot effect changes only its part.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amscr_ros.model.discretization import get_discretization
from amscr_ros.model.response import respond
from amscr_ros.rig.coils import in_plane_field
from amscr_ros.rig.errors import RigInputError, SceneError
from amscr_ros.rig.plant import (
    PLANT_EFFECT_ORDER,
    FieldNonuniformity,
    PsiSpread,
    Relaxation,
    RobotPlant,
    TrueDiscretization,
)
from amscr_ros.rig.robot_config import load_robot
from amscr_ros.rig.scene import Scene, build_effect, known_effects, load_scene

TIP_EXACT = 1e-9  # the plant against model.respond on the same field history, rad
FIELD = 30_000.0  # A/m
# 0 -> 300 -> -300 deg: three snaps of the conventional robot (at 208.5, 151.5, -208.5 deg)
HISTORY_DEG = np.concatenate([np.linspace(0.0, 300.0, 121), np.linspace(295.0, -300.0, 240)])


@pytest.fixture(scope="module")
def robot():
    return load_robot("conventional")


def scene_with(*effects: object, seed: int = 0) -> Scene:
    return Scene(name="test", seed=seed, effects={"robot": {e.effect_name: e for e in effects}})  # type: ignore[attr-defined]


def drive(plant: RobotPlant, phis_rad: np.ndarray, magnitude: float = FIELD, dt: float = 0.01):
    return [plant.update(in_plane_field(magnitude, ph), i * dt) for i, ph in enumerate(phis_rad)]


def test_ideal_plant_equals_model_respond(robot) -> None:
    plant = RobotPlant(robot, scene=load_scene("ideal"))
    assert plant.parts == () and plant.rod.n == robot.n and plant.tau_s == 0.0
    phis = np.radians(HISTORY_DEG)
    states = drive(plant, phis)
    ref = respond(robot, phis, FIELD)
    np.testing.assert_allclose([s.tip_rad for s in states], ref.tip_rad, rtol=0.0, atol=TIP_EXACT)
    np.testing.assert_allclose(
        np.stack([s.theta for s in states]), ref.theta, rtol=0.0, atol=TIP_EXACT
    )
    assert [s.branch for s in states] == ref.branch.tolist()
    assert sum(s.snapped for s in states) == len(ref.snaps) == 3
    np.testing.assert_allclose(states[-1].shape_xy_m, robot.shape(ref.theta[-1]), atol=1e-12)
    assert all(s.stable and s.margin > 0.0 for s in states)
    np.testing.assert_allclose([s.magnitude for s in states], FIELD, rtol=1e-12)


def test_direction_is_unwrapped_near_the_previous_one(robot) -> None:
    plant = RobotPlant(robot)
    states = drive(plant, np.radians(np.arange(0.0, 721.0, 5.0)))
    np.testing.assert_allclose(states[-1].phi, math.radians(720.0), atol=1e-12)
    assert np.all(np.diff([s.phi for s in states]) > 0.0)  # no 2 pi jumps
    # a zero field keeps the direction; the out-of-plane component is ignored
    before = plant.state.phi
    assert plant.update([0.0, 0.0, 0.0], 100.0).phi == before
    h = in_plane_field(FIELD, before)
    a = plant.update(h, 101.0).tip_rad
    b = plant.update(h + np.array([0.0, 0.0, 5e4]), 102.0).tip_rad
    assert a == b


def test_invalid_field_is_an_error(robot) -> None:
    plant = RobotPlant(robot)
    with pytest.raises(RigInputError, match="must be finite"):
        plant.update([np.nan, 0.0, 0.0], 0.0)
    with pytest.raises(RigInputError, match=r"shape \(3,\)"):
        plant.update([1.0, 2.0], 0.0)
    with pytest.raises(RigInputError, match="time t"):
        plant.update([0.0, 1.0, 0.0], math.inf)


def test_true_discretization_changes_only_the_rod(robot) -> None:
    eff = TrueDiscretization(n_true=40, discretization="trapezoid")
    plant = RobotPlant(robot, scene=scene_with(eff))
    assert plant.parts == ("true_discretization",) and plant.tau_s == 0.0
    fine = robot.with_(n=40, discretization="trapezoid")
    assert plant.robot == fine and plant.model_robot == robot
    np.testing.assert_array_equal(plant.rod.psi, fine.psi)  # no spread
    np.testing.assert_array_equal(plant.rod.weights, get_discretization("trapezoid").weights(40))
    phis = np.radians(HISTORY_DEG[:121])
    states = drive(plant, phis)
    ref = respond(fine, phis, FIELD)
    np.testing.assert_allclose([s.tip_rad for s in states], ref.tip_rad, atol=TIP_EXACT)
    assert states[-1].shape_xy_m.shape == (41, 2)
    # before the snaps (which move with n), close to the coarse model but not equal to it
    early = phis[:61]  # 0..150 deg
    coarse = respond(robot, early, FIELD).tip_rad
    assert 1e-4 < np.max(np.abs(ref.tip_rad[:61] - coarse)) < math.radians(15.0)


def test_psi_spread_changes_only_psi_and_is_seeded(robot) -> None:
    eff = PsiSpread(sigma_deg=3.0)
    plant = RobotPlant(robot, scene=scene_with(eff, seed=5))
    assert plant.parts == ("psi_spread",)
    assert plant.robot == robot
    np.testing.assert_array_equal(plant.rod.weights, robot.weights)
    spread = plant.rod.psi - robot.psi
    assert np.all(spread != 0.0) and np.std(spread) < math.radians(3.0) * 3
    again = RobotPlant(robot, scene=scene_with(eff, seed=5))
    np.testing.assert_array_equal(again.rod.psi, plant.rod.psi)
    other = RobotPlant(robot, scene=scene_with(eff, seed=6))
    assert not np.array_equal(other.rod.psi, plant.rod.psi)
    expected = np.random.default_rng(
        np.random.SeedSequence(5, spawn_key=(__import__("zlib").crc32(b"plant"),))
    ).normal(0.0, math.radians(3.0), robot.n)
    np.testing.assert_allclose(spread, expected, atol=1e-15)
    tip = drive(plant, np.radians([0.0, 90.0]))[-1].tip_rad
    ideal = drive(RobotPlant(robot), np.radians([0.0, 90.0]))[-1].tip_rad
    assert tip != ideal and abs(tip - ideal) < math.radians(10.0)
    assert (
        RobotPlant(robot, scene=scene_with(PsiSpread(sigma_deg=0.0))).rod.psi.tolist()
        == robot.psi.tolist()
    )


def test_field_nonuniformity_changes_only_the_weights(robot) -> None:
    eff = FieldNonuniformity(gradient_per_mm=0.004)
    plant = RobotPlant(robot, scene=scene_with(eff))
    assert plant.parts == ("field_nonuniformity",) and plant.robot == robot
    np.testing.assert_array_equal(plant.rod.psi, robot.psi)
    np.testing.assert_allclose(
        plant.rod.weights, robot.weights * (1.0 + 0.004 * 25.0 * robot.s_nodes)
    )
    phis = np.radians([0.0, 60.0, 120.0])
    ideal = drive(RobotPlant(robot), phis)
    states = drive(plant, phis)
    # a stronger field toward the tip bends the robot further toward the field;
    # |H| reported at the clamp
    assert all(abs(s.tip_rad) > abs(i.tip_rad) for s, i in zip(states[1:], ideal[1:], strict=True))
    assert states[-1].magnitude == pytest.approx(FIELD)
    zero = drive(
        RobotPlant(robot, scene=scene_with(FieldNonuniformity(gradient_per_mm=0.0))), phis
    )
    np.testing.assert_allclose(
        [s.tip_rad for s in zero], [i.tip_rad for i in ideal], atol=TIP_EXACT
    )


def test_field_nonuniformity_must_keep_the_field_positive(robot) -> None:
    long_robot = robot.with_(params=robot.params.__class__(free_length_m=0.1))
    with pytest.raises(SceneError, match="field_nonuniformity.*reverse"):
        RobotPlant(long_robot, scene=scene_with(FieldNonuniformity(gradient_per_mm=-0.02)))


def test_relaxation_lags_the_equilibrium(robot) -> None:
    tau = 0.1
    plant = RobotPlant(robot, scene=scene_with(Relaxation(tau_s=tau)))
    ideal = RobotPlant(robot)
    assert plant.parts == ("relaxation",) and plant.robot == robot and plant.tau_s == tau
    np.testing.assert_array_equal(plant.rod.psi, robot.psi)
    np.testing.assert_array_equal(plant.rod.weights, robot.weights)
    h = in_plane_field(FIELD, math.radians(90.0))
    eq = ideal.update(h, 0.0).theta
    s0 = plant.update(h, 0.0)
    np.testing.assert_array_equal(s0.theta, np.zeros(robot.n))  # no time has passed yet
    s1 = plant.update(h, 0.05)
    np.testing.assert_allclose(s1.theta, eq * (1.0 - math.exp(-0.5)), atol=1e-12)
    assert s1.branch == 0 and s1.stable  # of the equilibrium
    plant.update(h, 0.04)  # time going back counts as no time
    np.testing.assert_allclose(plant.state.theta, s1.theta, atol=1e-15)
    s2 = plant.update(h, 5.0)
    np.testing.assert_allclose(s2.theta, eq, atol=1e-9)


def test_effects_apply_in_fixed_order_and_combine(robot) -> None:
    effects = {
        "relaxation": Relaxation(tau_s=0.01),
        "psi_spread": PsiSpread(sigma_deg=1.0),
        "true_discretization": TrueDiscretization(n_true=20),
    }
    plant = RobotPlant(robot, scene=Scene(name="mix", seed=1, effects={"robot": effects}))
    assert plant.parts == ("true_discretization", "psi_spread", "relaxation")
    assert plant.rod.n == 20 and plant.rod.psi.shape == (20,)
    assert set(PLANT_EFFECT_ORDER) == set(known_effects("robot")["robot"])


def test_effect_parameters_are_validated() -> None:
    with pytest.raises(
        SceneError, match=r"robot.true_discretization: parameter n_true=0 out of range"
    ):
        TrueDiscretization(n_true=0)
    with pytest.raises(SceneError, match="discretization='midpoint'.*paper, trapezoid"):
        TrueDiscretization(discretization="midpoint")
    with pytest.raises(SceneError, match=r"sigma_deg=-1.0 out of range; allowed: \[0, 45\] deg"):
        PsiSpread(sigma_deg=-1.0)
    with pytest.raises(SceneError, match="tau_s"):
        Relaxation(tau_s=math.nan)
    with pytest.raises(SceneError, match="gradient_per_mm"):
        FieldNonuniformity(gradient_per_mm=0.5)
    with pytest.raises(SceneError, match="n_true must be a whole number"):
        build_effect("robot", "true_discretization", {"n_true": 2.5})


def test_unknown_robot_effect_lists_known_ones(tmp_path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\neffects:\n  robot:\n    gravity_field: {g: 9.81}\n")
    with pytest.raises(SceneError) as info:
        load_scene(path)
    text = str(info.value)
    assert "unknown robot effect 'gravity_field'" in text
    for name in ("field_nonuniformity", "psi_spread", "relaxation", "true_discretization"):
        assert name in text


def test_scene_file_with_robot_effects_loads(tmp_path, robot) -> None:
    path = tmp_path / "robotfx.yaml"
    path.write_text(
        "name: robotfx\nseed: 3\neffects:\n  robot:\n"
        "    relaxation: {tau_s: 0.02}\n"
        "    true_discretization: {n_true: 30, discretization: paper}\n"
    )
    plant = RobotPlant(robot, scene=load_scene(path))
    assert plant.parts == ("true_discretization", "relaxation")
    assert plant.rod.n == 30 and plant.robot.discretization == "paper" and plant.tau_s == 0.02
