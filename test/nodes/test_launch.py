"""launch/rig.launch.py.

It compiles; its structure against stand-ins of launch / launch_ros; the real API if
installed. launch and launch_ros are not pip-installable here, so the structure test replaces them
(and ament_index_python) with recording stand-ins: every class stores its arguments, and
the test checks what the file builds (nodes, parameter files, arguments, the shutdown
when the sweep exits). Where the real packages are importable, the file is also loaded
with them.
"""

from __future__ import annotations

import importlib.util
import py_compile
import sys
import types
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]
LAUNCH_FILE = REPO / "launch" / "rig.launch.py"
NODES = ("coil_driver", "rig_sim", "tracker", "predictor", "recorder", "sweep")
ARGUMENTS = {
    "robot": "conventional",
    "scene": "ideal",
    "experiment": "reference_sweep",
    "record": "true",
    "bag_dir": "bags/",
}


def load(path: Path) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location("rig_launch_under_test", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_launch_file_compiles(tmp_path: Path) -> None:
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / "rig.launch.pyc"), doraise=True)


class Recorded:
    """A stand-in class: keeps its constructor arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


def stand_ins(share: Path) -> dict[str, types.ModuleType]:
    modules = {}
    layout = {
        "launch": ["LaunchDescription"],
        "launch.actions": [
            "DeclareLaunchArgument",
            "EmitEvent",
            "LogInfo",
            "RegisterEventHandler",
        ],
        "launch.conditions": ["IfCondition"],
        "launch.event_handlers": ["OnProcessExit"],
        "launch.events": ["Shutdown"],
        "launch.substitutions": ["LaunchConfiguration"],
        "launch_ros": [],
        "launch_ros.actions": ["Node"],
        "launch_ros.parameter_descriptions": ["ParameterValue"],
    }
    for name, classes in layout.items():
        module = types.ModuleType(name)
        for cls in classes:
            setattr(module, cls, type(cls, (Recorded,), {}))
        modules[name] = module
    ament = types.ModuleType("ament_index_python.packages")

    def get_package_share_directory(package: str) -> str:
        assert package == "amscr_ros", package
        return str(share)

    ament.get_package_share_directory = get_package_share_directory
    modules["ament_index_python"] = types.ModuleType("ament_index_python")
    modules["ament_index_python.packages"] = ament
    return modules


def test_launch_description_structure(monkeypatch: pytest.MonkeyPatch) -> None:
    # the source tree's config/ has the layout of share/amscr_ros/config
    for name, module in stand_ins(REPO).items():
        monkeypatch.setitem(sys.modules, name, module)
    ld = load(LAUNCH_FILE).generate_launch_description()
    entities = ld.args[0]
    kinds = [type(e).__name__ for e in entities]

    declared = {
        e.args[0]: e.kwargs["default_value"]
        for e, kind in zip(entities, kinds, strict=True)
        if kind == "DeclareLaunchArgument"
    }
    assert declared == ARGUMENTS

    nodes = {e.kwargs["executable"]: e for e in entities if type(e).__name__ == "Node"}
    assert tuple(nodes) == NODES
    for exe, node in nodes.items():
        assert node.kwargs["package"] == "amscr_ros" and node.kwargs["name"] == exe
        params = node.kwargs["parameters"]
        assert (
            Path(params[0]) == REPO / "config" / "nodes" / f"{exe}.yaml"
            and Path(params[0]).is_file()
        )
        for value in params[1].values() if len(params) > 1 else ():
            if type(value).__name__ == "ParameterValue":
                assert (
                    value.args[0].args[0] in ARGUMENTS
                )  # a LaunchConfiguration of a declared argument

    def config(node: Any, key: str) -> str:
        value = node.kwargs["parameters"][1][key]
        return value.args[0].args[0]

    assert (
        config(nodes["sweep"], "experiment") == "experiment"
        and config(nodes["sweep"], "record") == "record"
    )
    assert nodes["sweep"].kwargs["parameters"][1]["record"].kwargs["value_type"] is bool
    assert config(nodes["rig_sim"], "robot") == config(nodes["predictor"], "robot") == "robot"
    assert config(nodes["coil_driver"], "scene") == config(nodes["rig_sim"], "scene") == "scene"
    assert config(nodes["recorder"], "output_dir") == "bag_dir"
    assert (
        nodes["recorder"].kwargs["parameters"][1]["autostart"] is False
    )  # the sweep starts the recording
    condition = nodes["recorder"].kwargs["condition"]
    assert type(condition).__name__ == "IfCondition" and condition.args[0].args[0] == "record"

    (handler,) = [e for e in entities if type(e).__name__ == "RegisterEventHandler"]
    on_exit = handler.args[0]
    assert (
        type(on_exit).__name__ == "OnProcessExit"
        and on_exit.kwargs["target_action"] is nodes["sweep"]
    )
    emits = [a for a in on_exit.kwargs["on_exit"] if type(a).__name__ == "EmitEvent"]
    assert len(emits) == 1 and type(emits[0].kwargs["event"]).__name__ == "Shutdown"


def test_launch_description_with_the_real_launch_api() -> None:
    try:
        from launch_ros.actions import Node  # noqa: F401

        from launch import LaunchDescription
    except ImportError:
        pytest.skip("launch / launch_ros are not installed (a ROS 2 install has them)")
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        get_package_share_directory("amscr_ros")
    except (ImportError, PackageNotFoundError):
        pytest.skip(
            "amscr_ros is not installed in an ament prefix "
            "(colcon build, then source install/setup.bash)"
        )
    ld = load(LAUNCH_FILE).generate_launch_description()
    assert isinstance(ld, LaunchDescription)
    assert {a.name for a in ld.get_launch_arguments()} == set(ARGUMENTS)
