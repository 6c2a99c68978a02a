"""The import direction of architecture.md, checked on the source.

Every import, also the ones inside functions: nodes and the command line on top; rig and
bags in the middle; model and vision at the ground; nothing outside nodes/ imports rclpy
but the benchmarks that time the nodes over DDS (the ``needs="rclpy"`` sections).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "amscr_ros"

# what each layer may import from the package (besides itself and the shared roots)
SHARED = {
    "amscr_ros",
    "amscr_ros.errors",
    "amscr_ros.validation",
    "amscr_ros.config_paths",
    "amscr_ros.params",
    "amscr_ros.lazy",
}
ALLOWED = {
    "model": set(),
    "vision": set(),
    "rig": {"model", "vision", "bags.topics"},
    "bags": {"model"},
    "nodes": {"model", "vision", "rig", "bags", "nodes"},
    "fit": {"model", "vision", "rig", "bags"},
    "bench": {"model", "vision", "rig", "bags", "nodes", "bringup", "plots", "fit"},
    "bringup": {"model", "vision", "rig", "bags", "nodes"},
    "cli": {
        "model",
        "vision",
        "rig",
        "bags",
        "nodes",
        "bench",
        "bringup",
        "plots",
        "report",
        "fit",
    },
}


def ros_client_benchmarks() -> set[str]:
    """The benchmark modules that measure the nodes over DDS (``needs="rclpy"``).

    architecture.md's "nothing outside nodes/ imports rclpy" protects the core; a
    benchmark of the nodes' latency is itself a ROS client (it publishes and subscribes
    to time them), so it may import ROS, and only it: the registry says which ones,
    and the registry itself (amscr_ros/bench/__init__.py) imports no ROS.
    """
    from amscr_ros.bench import SECTIONS

    return {
        section.module.removeprefix("amscr_ros.").replace(".", "/") + ".py"
        for section in SECTIONS
        if section.needs == "rclpy"
    }


ROS_MODULES = (
    "rclpy",
    "rcl_interfaces",
    "std_msgs",
    "sensor_msgs",
    "geometry_msgs",
    "diagnostic_msgs",
    "std_srvs",
    "visualization_msgs",
    "builtin_interfaces",
    "amscr_msgs",
    "launch",
    "launch_ros",
)


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return found


def layer_files(layer: str) -> list[Path]:
    return sorted((PACKAGE / layer).rglob("*.py"))


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_layer_imports_only_what_is_below_it(layer: str) -> None:
    bad = []
    for path in layer_files(layer):
        for mod in imports_of(path):
            if not mod.startswith("amscr_ros") or mod in SHARED:
                continue
            part = mod.split(".")[1]
            dotted = ".".join(mod.split(".")[1:3])
            if part != layer and part not in ALLOWED[layer] and dotted not in ALLOWED[layer]:
                bad.append(f"{path.relative_to(PACKAGE.parent)} imports {mod}")
    assert not bad, "\n".join(bad)


def test_only_nodes_import_ros() -> None:
    exempt = ros_client_benchmarks()
    assert "bench/__init__.py" not in exempt
    assert all(path.startswith("bench/") for path in exempt), exempt
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if "nodes" in rel.parts or rel.as_posix() in exempt:
            continue
        for mod in imports_of(path):
            if mod.split(".")[0] in ROS_MODULES:
                bad.append(f"{path.relative_to(PACKAGE.parent)} imports {mod}")
    assert not bad, "\n".join(bad)
