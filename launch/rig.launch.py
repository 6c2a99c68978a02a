"""The whole simulated rig and one scripted experiment, recorded (ROS 2 Jazzy).

    ros2 launch amscr_ros rig.launch.py
    ros2 launch amscr_ros rig.launch.py experiment:=short_sweep scene:=noisy_coils bag_dir:=/data
    ros2 launch amscr_ros rig.launch.py record:=false namespace:=/rig2 log_level:=warn

Starts coil_driver, rig_sim, tracker, predictor, recorder (only with ``record:=true``)
and sweep, each with its parameters file from the package's share directory
(``share/amscr_ros/config/nodes/<node>.yaml``) and the launch arguments on top. The coil
driver is a managed node that starts unconfigured at 0 A: the launch configures and
activates it (``python -m amscr_ros.nodes.lifecycle_up coil_driver``, which retries what
DDS loses right after discovery) and starts the sweep once it is active. The sweep
starts and stops the recording itself (the recorder is started with ``autostart:
false``). When the sweep exits, the launch shuts everything down (the recorder finishes
its bag and the coil driver ramps to 0 A on the SIGINT that launch sends); when the
sweep failed (a bad experiment, no coil driver, the driver lost), or another node died
before that, the launch still shuts down and exits with status 1, the reason on its last
line.

Arguments: robot (conventional), scene (ideal), experiment (reference_sweep), record
(true), bag_dir (bags/, relative to the working directory), namespace ("" = the root:
every topic and service name is relative, so ``namespace:=/rig2`` moves the whole rig),
use_sim_time (false), log_level (info).
"""

from __future__ import annotations

import os
import sys
from typing import Any

from ament_index_python.packages import get_package_share_directory
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    LogInfo,
    RegisterEventHandler,
)
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription

PACKAGE = "amscr_ros"
NODES = ("coil_driver", "rig_sim", "tracker", "predictor", "recorder", "sweep")

ARGUMENTS = (
    (
        "robot",
        "conventional",
        "robot: a name in config/robots or a YAML path (rig_sim and predictor)",
    ),
    ("scene", "ideal", "scene of the simulated rig: a name in config/scenes or a YAML path"),
    ("experiment", "reference_sweep", "experiment: a name in config/experiments or a YAML path"),
    ("record", "true", "record every topic with the recorder; the sweep starts and stops it"),
    ("bag_dir", "bags/", "folder of the recorded bags"),
    ("namespace", "", "ROS namespace of the whole rig, e.g. /rig2 (default: the root)"),
    ("use_sim_time", "false", "every node on the simulated rig's /clock"),
    ("log_level", "info", "log level of every node: debug, info, warn, error or fatal"),
)


class RigFailed(RuntimeError):
    """The experiment failed: launch shuts down and exits with status 1."""


def params_file(node: str) -> str:
    """``share/amscr_ros/config/nodes/<node>.yaml``."""
    return os.path.join(get_package_share_directory(PACKAGE), "config", "nodes", f"{node}.yaml")


def text(name: str) -> ParameterValue:
    """A launch argument passed to a string parameter as a string (``123`` stays text)."""
    return ParameterValue(LaunchConfiguration(name), value_type=str)


def flag(name: str) -> ParameterValue:
    """A launch argument passed to a boolean parameter."""
    return ParameterValue(LaunchConfiguration(name), value_type=bool)


def rig_node(
    executable: str, overrides: dict | None = None, *, kind: Any = Node, **kwargs: Any
) -> Node:
    """One node of the rig: its params file, the overrides, namespace, sim time, log level.

    ``kind`` is ``LifecycleNode`` for a managed node (the coil driver).
    """
    parameters: list = [params_file(executable), {"use_sim_time": flag("use_sim_time")}]
    if overrides:
        parameters.append(overrides)
    return kind(
        package=PACKAGE,
        executable=executable,
        name=executable,
        namespace=LaunchConfiguration("namespace"),
        output="screen",
        parameters=parameters,
        ros_arguments=["--log-level", LaunchConfiguration("log_level")],
        **kwargs,
    )


def sweep_exited(event: Any, context: Any) -> list:
    """The sweep ended: shut down; a failed sweep makes the launch fail (exit status 1)."""
    if event.returncode != 0:
        raise RigFailed(
            f"the sweep failed (exit status {event.returncode}); its error is above; "
            "shutting the rig down"
        )
    return [
        LogInfo(msg="sweep finished: shutting the rig down"),
        EmitEvent(event=Shutdown(reason="sweep finished")),
    ]


def node_exited(event: Any, context: Any) -> list:
    """A node other than the sweep ended: a failure unless launch is shutting down."""
    if context.is_shutdown or event.returncode == 0:
        return []
    raise RigFailed(
        f"{event.action.name} stopped during the experiment (exit status {event.returncode}); "
        "shutting the rig down"
    )


def generate_launch_description() -> LaunchDescription:
    """The rig (module docstring)."""
    record = LaunchConfiguration("record")
    nodes = {
        "coil_driver": rig_node("coil_driver", {"scene": text("scene")}, kind=LifecycleNode),
        "rig_sim": rig_node("rig_sim", {"robot": text("robot"), "scene": text("scene")}),
        "tracker": rig_node("tracker"),
        "predictor": rig_node("predictor", {"robot": text("robot")}),
        "recorder": rig_node(
            "recorder",
            {"output_dir": text("bag_dir"), "autostart": False},
            condition=IfCondition(record),
        ),
        "sweep": rig_node(
            "sweep",
            {
                "experiment": text("experiment"),
                "record": flag("record"),
            },
        ),
    }
    sweep = nodes["sweep"]
    # configure, then activate the driver (retrying what DDS loses right after
    # discovery), then start the sweep: see amscr_ros/nodes/lifecycle_up.py
    driver_up = ExecuteProcess(
        cmd=[
            sys.executable,
            "-m",
            "amscr_ros.nodes.lifecycle_up",
            "coil_driver",
            "--namespace",
            LaunchConfiguration("namespace"),
        ],
        name="lifecycle_up",
        output="screen",
    )

    def driver_up_exited(event: Any, context: Any) -> list:
        if context.is_shutdown:
            return []
        if event.returncode != 0:
            raise RigFailed(
                f"the coil driver could not be brought up (exit status {event.returncode}); "
                "its error is above; shutting the rig down"
            )
        return [LogInfo(msg="coil driver active: starting the sweep"), sweep]

    lifecycle = [
        driver_up,
        RegisterEventHandler(OnProcessExit(target_action=driver_up, on_exit=driver_up_exited)),
    ]
    watchers = [
        RegisterEventHandler(OnProcessExit(target_action=node, on_exit=node_exited))
        for name, node in nodes.items()
        if name != "sweep"
    ]
    return LaunchDescription(
        [
            *(
                DeclareLaunchArgument(name, default_value=default, description=description)
                for name, default, description in ARGUMENTS
            ),
            *(node for name, node in nodes.items() if name != "sweep"),
            *lifecycle,
            *watchers,
            RegisterEventHandler(
                OnProcessExit(
                    target_action=nodes["sweep"],
                    on_exit=sweep_exited,
                )
            ),
        ]
    )
