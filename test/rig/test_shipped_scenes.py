"""Every scene shipped in config/scenes loads.

Each builds only what it names, and names real effects.
"""

from __future__ import annotations

import pytest

from amscr_ros.config_paths import config_dir
from amscr_ros.rig.scene import load_scene

SCENES = sorted(p.stem for p in (config_dir() / "scenes").glob("*.yaml"))


def test_the_expected_scenes_are_shipped() -> None:
    assert {"ideal", "noisy_coils", "noisy_camera", "realistic"} <= set(SCENES)


@pytest.mark.parametrize("name", SCENES)
def test_shipped_scene_loads(name: str) -> None:
    scene = load_scene(name)
    assert scene.name == name
    if name == "ideal":
        assert scene.is_ideal
    else:
        assert not scene.is_ideal and scene.description


def test_realistic_scene_has_every_group() -> None:
    scene = load_scene("realistic")
    assert all(scene.effects_in(group) for group in ("coils", "robot", "camera"))
