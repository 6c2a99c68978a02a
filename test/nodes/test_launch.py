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
    "namespace": "",
    "use_sim_time": "false",
    "log_level": "info",
}


def load(path: Path) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location("rig_launch_under_test", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["rig_launch_under_test"] = module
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
            "ExecuteProcess",
            "LogInfo",
            "RegisterEventHandler",
        ],
        "launch.conditions": ["IfCondition"],
        "launch.event_handlers": ["OnProcessExit"],
        "launch.events": ["Shutdown"],
        "launch.substitutions": ["LaunchConfiguration"],
        "launch_ros": [],
        "launch_ros.actions": ["Node", "LifecycleNode"],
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

    handlers = [e.args[0] for e in entities if type(e).__name__ == "RegisterEventHandler"]
    exits = [h for h in handlers if type(h).__name__ == "OnProcessExit"]
    assert len(exits) == len(handlers)
    # the coil driver is managed: lifecycle_up configures and activates it (with
    # retries), and the sweep starts only when that exited 0
    (driver_up,) = [e for e in entities if type(e).__name__ == "ExecuteProcess"]
    cmd = driver_up.kwargs["cmd"]
    assert cmd[1:4] == ["-m", "amscr_ros.nodes.lifecycle_up", "coil_driver"]
    assert cmd[4] == "--namespace" and cmd[5].args[0] == "namespace"
    (on_up,) = [h for h in exits if h.kwargs["target_action"] is driver_up]
    running = types.SimpleNamespace(is_shutdown=False)
    started_later = on_up.kwargs["on_exit"](Exited(0, "lifecycle_up-6"), running)
    assert [type(a).__name__ for a in started_later] == ["LogInfo", "Node"]
    module = sys.modules["rig_launch_under_test"]
    with pytest.raises(module.RigFailed, match="could not be brought up"):
        on_up.kwargs["on_exit"](Exited(1, "lifecycle_up-6"), running)
    assert on_up.kwargs["on_exit"](Exited(1), types.SimpleNamespace(is_shutdown=True)) == []
    nodes = {
        e.kwargs["executable"]: e
        for e in (*entities, *started_later)
        if type(e).__name__ in ("Node", "LifecycleNode")
    }
    assert set(nodes) == set(NODES)
    assert type(nodes["coil_driver"]).__name__ == "LifecycleNode"
    assert nodes["sweep"] is started_later[1]
    assert "require_active_driver" not in nodes["sweep"].kwargs["parameters"][2]
    for exe, node in nodes.items():
        assert node.kwargs["package"] == "amscr_ros" and node.kwargs["name"] == exe
        # the whole rig moves with namespace:=, and every node gets the log level
        assert node.kwargs["namespace"].args[0] == "namespace"
        level = node.kwargs["ros_arguments"]
        assert level[0] == "--log-level" and level[1].args[0] == "log_level"
        params = node.kwargs["parameters"]
        assert (
            Path(params[0]) == REPO / "config" / "nodes" / f"{exe}.yaml"
            and Path(params[0]).is_file()
        )
        sim_time = params[1]["use_sim_time"]
        assert sim_time.args[0].args[0] == "use_sim_time" and sim_time.kwargs["value_type"] is bool
        for value in params[2].values() if len(params) > 2 else ():
            if type(value).__name__ == "ParameterValue":
                assert (
                    value.args[0].args[0] in ARGUMENTS
                )  # a LaunchConfiguration of a declared argument

    def config(node: Any, key: str) -> str:
        value = node.kwargs["parameters"][2][key]
        return value.args[0].args[0]

    assert (
        config(nodes["sweep"], "experiment") == "experiment"
        and config(nodes["sweep"], "record") == "record"
    )
    assert nodes["sweep"].kwargs["parameters"][2]["record"].kwargs["value_type"] is bool
    assert config(nodes["rig_sim"], "robot") == config(nodes["predictor"], "robot") == "robot"
    assert config(nodes["coil_driver"], "scene") == config(nodes["rig_sim"], "scene") == "scene"
    assert config(nodes["recorder"], "output_dir") == "bag_dir"
    assert (
        nodes["recorder"].kwargs["parameters"][2]["autostart"] is False
    )  # the sweep starts the recording
    condition = nodes["recorder"].kwargs["condition"]
    assert type(condition).__name__ == "IfCondition" and condition.args[0].args[0] == "record"

    watched = {h.kwargs["target_action"].kwargs["executable"]: h for h in exits if h is not on_up}
    assert set(watched) == set(NODES)  # every node's exit is handled
    assert watched["sweep"].kwargs["on_exit"] is module.sweep_exited
    assert all(watched[n].kwargs["on_exit"] is module.node_exited for n in NODES if n != "sweep")


class Exited:
    """A stand-in of launch's ProcessExited event."""

    def __init__(self, returncode: int, name: str = "sweep-6") -> None:
        self.returncode = returncode
        self.action = types.SimpleNamespace(name=name)


def test_the_exit_handlers_fail_the_launch_on_a_failure(monkeypatch: pytest.MonkeyPatch) -> None:
    for name, module in stand_ins(REPO).items():
        monkeypatch.setitem(sys.modules, name, module)
    rig = load(LAUNCH_FILE)
    running = types.SimpleNamespace(is_shutdown=False)
    # the sweep finished: shut down cleanly (launch exits 0)
    actions = rig.sweep_exited(Exited(0), running)
    assert [type(a).__name__ for a in actions] == ["LogInfo", "EmitEvent"]
    assert type(actions[1].kwargs["event"]).__name__ == "Shutdown"
    # the sweep failed: an exception, which launch turns into a shutdown and exit status 1
    with pytest.raises(rig.RigFailed, match=r"the sweep failed \(exit status 2\)"):
        rig.sweep_exited(Exited(2), running)
    # another node died during the run; the same node stopped by the shutdown is fine
    with pytest.raises(rig.RigFailed, match=r"coil_driver-1 stopped during the experiment"):
        rig.node_exited(Exited(-9, "coil_driver-1"), running)
    assert rig.node_exited(Exited(-2, "rig_sim-2"), types.SimpleNamespace(is_shutdown=True)) == []
    assert rig.node_exited(Exited(0, "tracker-3"), running) == []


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
