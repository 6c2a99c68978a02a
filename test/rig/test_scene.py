"""Scene files and the effect registry: loading, errors naming the culprit, rng streams."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from amscr_ros import config_paths
from amscr_ros.rig import scene as scene_mod
from amscr_ros.rig.errors import SceneError
from amscr_ros.rig.scene import (
    Scene,
    check_number,
    effect_parameters,
    import_effect_modules,
    known_effects,
    load_scene,
    register_effect,
)

COIL_EFFECTS = {
    "coil_response",
    "current_noise",
    "dac_quantization",
    "thermal",
    "command_latency",
    "calibration_mismatch",
}


@pytest.fixture
def scratch_registry(monkeypatch: pytest.MonkeyPatch) -> dict[str, dict[str, type]]:
    """A copy of the registry, so that test effects do not leak into other tests."""
    import_effect_modules()
    copy = {g: dict(v) for g, v in scene_mod._REGISTRY.items()}
    monkeypatch.setattr(scene_mod, "_REGISTRY", copy)
    return copy


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_ideal_scene_by_name() -> None:
    s = load_scene("ideal")
    assert s.name == "ideal" and s.is_ideal and dict(s.effects) == {}
    assert s.effect("coils", "thermal") is None
    assert dict(s.effects_in("coils")) == {} and Scene.ideal().is_ideal


def test_noisy_coils_scene() -> None:
    s = load_scene("noisy_coils")
    assert set(s.effects) == {"coils"}
    resp = s.effect("coils", "coil_response")
    assert resp is not None and 0.01 <= resp.inductance_h <= 0.05 and resp.supply_voltage_v == 48.0
    assert s.effect("coils", "current_noise").sigma_a == 0.005
    assert s.effect("camera", "sensor_noise") is None
    assert s.source is not None and s.source.name == "noisy_coils.yaml"


def test_load_by_path_and_search_dirs(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "description: mine\neffects:\n  coils:\n    current_noise: {sigma_a: 0.01}\n",
        "mine.yaml",
    )
    s = load_scene(path)
    assert s.name == "mine" and s.seed == 0 and s.effect("coils", "current_noise").sigma_a == 0.01
    assert load_scene("mine", search_dirs=[tmp_path]) == s
    assert load_scene(str(path)) == s


def test_known_effects_lists_every_group() -> None:
    import_effect_modules()
    known = known_effects()
    assert set(known) == {"coils", "robot", "camera"}
    assert COIL_EFFECTS <= set(known["coils"])
    assert known_effects("coils") == {"coils": known["coils"]}
    assert effect_parameters("coils", "current_noise") == {"sigma_a": 0.005}


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            "effects:\n  coils:\n    curent_noise: {}\n",
            r"effects\.coils\.curent_noise: unknown coils effect 'curent_noise'; "
            r"known coils effects: "
            r"calibration_mismatch, coil_response, command_latency, current_noise",
        ),
        (
            "effects:\n  coils:\n    current_noise: {sigma: 1}\n",
            r"unknown parameter 'sigma'; known parameters: sigma_a",
        ),
        (
            "effects:\n  coils:\n    current_noise: {sigma_a: -0.1}\n",
            r"current_noise: effect coils\.current_noise: parameter sigma_a=-0\.1 out of range; "
            r"allowed: \[0, 1\] A",
        ),
        (
            "effects:\n  coils:\n    current_noise: {sigma_a: big}\n",
            r"effects\.coils\.current_noise\.sigma_a must be a number, got 'big'",
        ),
        ("effects:\n  coils:\n    current_noise: {sigma_a: .nan}\n", "must be a number, got nan"),
        (
            "effects:\n  coils:\n    dac_quantization: {bits: 12.5}\n",
            "bits must be a whole number",
        ),
        (
            "effects:\n  coils:\n    calibration_mismatch: {gain_error: [0.1, 0.2]}\n",
            "list of 3 values, got 2",
        ),
        (
            "effects:\n  coils:\n    thermal: {ambient_c: 25, trip_c: 20}\n",
            r"trip_c=20\.0 out of range",
        ),
        (
            "effects:\n  coilz: {}\n",
            "unknown effect group 'coilz'; known groups: coils, robot, camera",
        ),
        ("efects: {}\n", "unknown key 'efects'; known keys: name, description, seed, effects"),
        ("seed: -3\n", "seed must be a whole number >= 0"),
        ("effects:\n  coils:\n    current_noise: 3\n", "must be a mapping of parameters"),
        ("effects: [1, 2]\n", "effects must be a mapping"),
        ("effects:\n  coils:\n    current_noise: {sigma_a: 0.1\n", "YAML syntax error at line"),
        ("- just\n- a list\n", "a scene file must be a mapping"),
    ],
)
def test_scene_errors_name_file_and_culprit(tmp_path: Path, text: str, match: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(SceneError, match=match) as info:
        load_scene(path)
    message = str(info.value)
    assert message.startswith(str(path)) and "\n" not in message


def test_unknown_scene_name_lists_known(tmp_path: Path) -> None:
    write(tmp_path, "{}\n", "a.yaml")
    write(tmp_path, "{}\n", "b.yaml")
    with pytest.raises(SceneError, match="scene 'c' not found; known: a, b"):
        load_scene("c", search_dirs=[tmp_path])
    with pytest.raises(SceneError, match="scene file not found"):
        load_scene(tmp_path / "missing.yaml")


def test_missing_effects_is_ideal(tmp_path: Path) -> None:
    assert load_scene(write(tmp_path, "name: x\neffects:\n")).is_ideal
    assert load_scene(write(tmp_path, "", "empty.yaml")).is_ideal


def test_list_parameters_become_tuples(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "effects:\n  coils:\n    calibration_mismatch:\n"
        "      gain_error: [0.02, 0, -0.01]\n"
        "      cross_coupling: [[0, 0.01, 0], [0, 0, 0], [0, 0, 0]]\n",
    )
    eff = load_scene(path).effect("coils", "calibration_mismatch")
    assert eff.gain_error == (0.02, 0.0, -0.01) and eff.cross_coupling[0] == (0.0, 0.01, 0.0)
    hash(eff)  # frozen and hashable


def test_register_effect_contract(scratch_registry: dict[str, dict[str, type]]) -> None:
    @register_effect("robot", "test_sag")
    @dataclass(frozen=True)
    class Sag:
        g: float = 9.81

        def __post_init__(self) -> None:
            check_number(self, "g", low=0.0, high=100.0, unit="m/s^2")

    assert Sag.effect_group == "robot" and Sag.effect_name == "test_sag"
    assert "test_sag" in known_effects("robot")["robot"]
    with pytest.raises(SceneError, match="effect robot.test_sag .* already registered"):
        register_effect("robot", "test_sag")(dataclass(frozen=True)(type("Other", (), {})))
    with pytest.raises(SceneError, match="must be a frozen dataclass"):
        register_effect("robot", "mutable")(
            dataclass(type("Mutable", (), {"__annotations__": {"a": float}, "a": 1.0}))
        )
    with pytest.raises(SceneError, match="every parameter needs a default; missing for a"):
        no_default = dataclass(frozen=True)(type("NoDef", (), {"__annotations__": {"a": float}}))
        register_effect("robot", "nodefault")(no_default)
    with pytest.raises(SceneError, match="unknown effect group 'lights'"):
        register_effect("lights", "x")
    with pytest.raises(
        SceneError, match=r"parameter g=-1\.0 out of range; allowed: \[0, 100\] m/s\^2"
    ):
        Sag(g=-1.0)


def test_scene_in_code_checks_instances() -> None:
    from amscr_ros.rig.coil_effects import CurrentNoise, Thermal

    s = Scene(name="code", effects={"coils": {"current_noise": CurrentNoise(sigma_a=0.01)}})
    assert s.effect("coils", "current_noise") == CurrentNoise(sigma_a=0.01)
    with pytest.raises(SceneError, match="must be a CurrentNoise, got Thermal"):
        Scene(name="bad", effects={"coils": {"current_noise": Thermal()}})
    with pytest.raises(TypeError):
        s.effects["coils"]["thermal"] = Thermal()  # type: ignore[index]
    assert dataclasses.replace(s, seed=3).seed == 3


def test_rng_streams_independent_and_reproducible() -> None:
    s = Scene(seed=7)
    a1, a2, b = (
        s.rng("coils.current_noise"),
        s.rng("coils.current_noise"),
        s.rng("camera.sensor_noise"),
    )
    x1, x2, y = a1.normal(size=8), a2.normal(size=8), b.normal(size=8)
    np.testing.assert_array_equal(x1, x2)
    assert not np.allclose(x1, y)
    assert not np.allclose(x1, Scene(seed=8).rng("coils.current_noise").normal(size=8))


def test_config_dir_is_the_repo_config(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv(config_paths.ENV_VAR, raising=False)
    assert config_paths.config_dir() == Path(__file__).resolve().parents[2] / "config"
    assert config_paths.config_path("scenes", "ideal.yaml").is_file()
    monkeypatch.setenv(config_paths.ENV_VAR, str(tmp_path))
    assert config_paths.config_dir() == tmp_path
    monkeypatch.setenv(config_paths.ENV_VAR, str(tmp_path / "nope"))
    with pytest.raises(config_paths.ConfigDirNotFoundError, match="is not a folder"):
        config_paths.config_dir()


def test_rig_core_imports_without_rclpy() -> None:
    code = (
        "import sys; sys.modules['rclpy'] = None\n"
        "import amscr_ros.rig.coils, amscr_ros.rig.driver, amscr_ros.rig.backends\n"
        "import amscr_ros.rig.scene\n"
        "amscr_ros.rig.scene.load_scene('noisy_coils')\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )
    assert done.returncode == 0, done.stderr
