r"""The whole simulated rig and one scripted experiment, recorded (ROS 2 Jazzy).

    ros2 launch amscr_ros rig.launch.py
    ros2 launch amscr_ros rig.launch.py experiment:=short_sweep scene:=noisy_coils \
        bag_dir:=/data/bags
    ros2 launch amscr_ros rig.launch.py record:=false

Starts coil_driver, rig_sim, tracker, predictor, recorder (only with ``record:=true``)
and sweep, each with its parameters file from the package's share directory
(``share/amscr_ros/config/nodes/<node>.yaml``) and the launch arguments on top. The sweep
starts and stops the recording itself (the recorder is started with ``autostart:
false``); when the sweep exits, the launch shuts everything down (the recorder finishes
its bag on the SIGINT that launch sends).

Arguments: robot (conventional), scene (ideal), experiment (reference_sweep), record
(true), bag_dir (bags/, relative to the working directory).
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription

PACKAGE = "amscr_ros"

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
)


def params_file(node: str) -> str:
    """``share/amscr_ros/config/nodes/<node>.yaml``."""
    return os.path.join(get_package_share_directory(PACKAGE), "config", "nodes", f"{node}.yaml")


def text(name: str) -> ParameterValue:
    """A launch argument passed to a string parameter as a string (``123`` stays text)."""
    return ParameterValue(LaunchConfiguration(name), value_type=str)


def rig_node(executable: str, overrides: dict | None = None, **kwargs) -> Node:
    parameters: list = [params_file(executable)]
    if overrides:
        parameters.append(overrides)
    return Node(
        package=PACKAGE,
        executable=executable,
        name=executable,
        output="screen",
        parameters=parameters,
        **kwargs,
    )


def generate_launch_description() -> LaunchDescription:
    record = LaunchConfiguration("record")
    sweep = rig_node(
        "sweep",
        {
            "experiment": text("experiment"),
            "record": ParameterValue(record, value_type=bool),
            # the coil driver is not a managed node yet (coils helper): nothing to ask
            "require_active_driver": False,
        },
    )
    return LaunchDescription(
        [
            *(
                DeclareLaunchArgument(name, default_value=default, description=description)
                for name, default, description in ARGUMENTS
            ),
            rig_node("coil_driver", {"scene": text("scene")}),
            rig_node("rig_sim", {"robot": text("robot"), "scene": text("scene")}),
            rig_node("tracker"),
            rig_node("predictor", {"robot": text("robot")}),
            rig_node(
                "recorder",
                {"output_dir": text("bag_dir"), "autostart": False},
                condition=IfCondition(record),
            ),
            sweep,
            RegisterEventHandler(
                OnProcessExit(
                    target_action=sweep,
                    on_exit=[
                        LogInfo(msg="sweep finished: shutting the rig down"),
                        EmitEvent(event=Shutdown(reason="sweep finished")),
                    ],
                )
            ),
        ]
    )
