"""The one configuration loader (amscr_ros.config_paths): name-or-path rule, YAML errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from amscr_ros.config_paths import (
    config_dir,
    is_config_name,
    known_configs,
    load_yaml,
    read_config_yaml,
    resolve_config,
)
from amscr_ros.errors import InputError
from amscr_ros.rig import load_rig_config, load_robot, load_scene
from amscr_ros.rig.errors import RigConfigError, RobotConfigError, SceneError


class MyError(InputError):
    pass


@pytest.mark.parametrize(
    ("text", "is_name"),
    [
        ("conventional", True),
        ("linear_optimal", True),
        ("conventional.yaml", False),
        ("./conventional", False),
        ("robots/conventional", False),
        ("a\\b", False),
        ("~/robot", False),
        ("v1.2", False),  # a suffix: a path
    ],
)
def test_one_name_or_path_rule(text: str, is_name: bool) -> None:
    assert is_config_name(text) is is_name
    assert not is_config_name(Path("conventional"))


def test_a_name_is_a_shipped_file_and_a_path_is_a_path(tmp_path: Path) -> None:
    assert resolve_config("robots", "conventional", what="robot") == (
        config_dir() / "robots" / "conventional.yaml"
    )
    (tmp_path / "mine.yml").write_text("a: 1\n")
    assert resolve_config("x", "mine", what="thing", search_dirs=[tmp_path]).name == "mine.yml"
    assert known_configs("x", search_dirs=[tmp_path]) == ["mine"]
    path, data = read_config_yaml("x", tmp_path / "mine.yml", what="thing")
    assert data == {"a": 1}
    # a name never leaves its folder: with a separator it is a path, and then it must exist
    with pytest.raises(MyError, match=r"robot file not found"):
        resolve_config("robots", "../robots/conventional", what="robot", error=MyError)


def test_unknown_names_list_the_known_ones() -> None:
    with pytest.raises(MyError, match=r"robot 'nope' not found; known: .*conventional") as info:
        resolve_config("robots", "nope", what="robot", error=MyError)
    assert "\n" not in str(info.value)


def test_yaml_errors_name_file_line_and_column(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: 1\nb: [1, 2\n")
    with pytest.raises(MyError) as info:
        load_yaml(bad, what="thing", error=MyError)
    msg = str(info.value)
    assert msg.startswith(f"{bad}: YAML syntax error at line 3, column 1: ") and "\n" not in msg
    with pytest.raises(MyError, match="cannot read the thing file"):
        load_yaml(tmp_path, what="thing", error=MyError)  # a folder


@pytest.mark.parametrize(
    ("load", "error", "what"),
    [(load_robot, RobotConfigError, "robot"), (load_scene, SceneError, "scene")],
)
def test_every_loader_follows_the_rule(tmp_path: Path, load, error, what) -> None:
    with pytest.raises(error, match=f"{what} 'no_such_thing' not found; known: "):
        load("no_such_thing")
    with pytest.raises(error, match=f"{what} file not found"):
        load(str(tmp_path / "missing.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("x: [\n")
    with pytest.raises(error, match="YAML syntax error at line 2, column 1"):
        load(str(bad))


def test_rig_file_by_path_or_name(tmp_path: Path) -> None:
    assert load_rig_config("rig") == load_rig_config()
    with pytest.raises(RigConfigError, match="rig config file not found"):
        load_rig_config(tmp_path / "nope.yaml")
    with pytest.raises(RigConfigError, match="rig config 'nope' not found; known: rig"):
        load_rig_config("nope")
