"""What every node shares: the Jazzy ``main()`` runner, QoS profiles, parameter helpers.

Nodes are thin adapters: message -> arrays -> core -> message. This module and
:mod:`amscr_ros.nodes.convert` are the only places that know rclpy idioms shared by all.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from amscr_ros.bags.topics import QOS_SENSOR_DATA, TOPICS

RELIABLE_QOS = QoSProfile(depth=10)
"""Commands and states: keep last 10, reliable, volatile (rig.md)."""
INPUT_QOS = QoSProfile(depth=100)
"""The predictor's field input: reliable like the publishers, but a deeper queue, so that
a callback that stalls for a few ms (a snap computed live) does not drop the fields that
arrive meanwhile (the predictor must see the history). Commands to the coil driver keep
the 10-deep queue: a backlog of stale requests would only add latency."""
SENSOR_QOS = qos_profile_sensor_data
"""Images and camera info: best effort, keep last 5 (rig.md)."""


def qos_for(topic: str) -> QoSProfile:
    """The QoS profile of a topic of the graph (see :mod:`amscr_ros.bags.topics`)."""
    spec = TOPICS.get(topic)
    return SENSOR_QOS if spec is not None and spec.qos == QOS_SENSOR_DATA else RELIABLE_QOS


def float_param(
    node: Node,
    name: str,
    default: float,
    description: str,
    *,
    low: float,
    high: float,
    read_only: bool = False,
) -> float:
    """Declare a double parameter with a range and a description; return its value."""
    desc = ParameterDescriptor(
        description=description,
        read_only=read_only,
        floating_point_range=[
            FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
        ],
    )
    return float(node.declare_parameter(name, float(default), desc).value)


def int_param(
    node: Node,
    name: str,
    default: int,
    description: str,
    *,
    low: int,
    high: int,
    read_only: bool = False,
) -> int:
    """Declare an integer parameter with a range and a description; return its value."""
    desc = ParameterDescriptor(
        description=description,
        read_only=read_only,
        integer_range=[IntegerRange(from_value=int(low), to_value=int(high), step=1)],
    )
    return int(node.declare_parameter(name, int(default), desc).value)


def str_param(
    node: Node, name: str, default: str, description: str, *, read_only: bool = True
) -> str:
    """Declare a string parameter (read-only by default: structure, not tuning)."""
    desc = ParameterDescriptor(description=description, read_only=read_only)
    return str(node.declare_parameter(name, str(default), desc).value)


def bool_param(
    node: Node, name: str, default: bool, description: str, *, read_only: bool = False
) -> bool:
    """Declare a boolean parameter."""
    desc = ParameterDescriptor(description=description, read_only=read_only)
    return bool(node.declare_parameter(name, bool(default), desc).value)


def reject_parameters(
    validators: dict[str, Callable[[Any], str | None]],
) -> Callable[[list[Any]], SetParametersResult]:
    """A set-parameters callback running ``validators[name](value)`` -> error text or None."""

    def callback(params: list[Any]) -> SetParametersResult:
        for p in params:
            check = validators.get(p.name)
            if check is not None:
                err = check(p.value)
                if err:
                    return SetParametersResult(successful=False, reason=f"{p.name}: {err}")
        return SetParametersResult(successful=True)

    return callback


EXECUTOR_ENV = "AMSCR_EXECUTOR"


def make_executor() -> Any:
    """The executor the nodes spin in.

    The SingleThreadedExecutor, or with ``AMSCR_EXECUTOR=events`` rclpy's experimental
    EventsExecutor (Jazzy). The latter costs
    about half the CPU per timer tick in isolation, but here it broke the sweep's self-exit
    and Ctrl-C handling, and a coil driver with a 1 kHz timer published nothing under it
    (100 % CPU): an opt-in for experiments, not the default.
    """
    choice = os.environ.get(EXECUTOR_ENV, "single").strip().lower()
    if choice not in ("events", "single"):
        from amscr_ros.errors import InputError

        raise InputError(f"{EXECUTOR_ENV} must be 'events' or 'single', got {choice!r}")
    if choice == "events":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except ImportError:
            pass
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """``main()`` the Jazzy way (ros2/demos).

    Spin inside ``try``; catch Ctrl-C and external shutdown; then ``destroy_node()`` and
    ``rclpy.try_shutdown()``.

    Discovery stays on the loopback interface unless the caller chose otherwise.
    A node whose configuration is invalid prints one line and exits with status 2.
    """
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from amscr_ros.errors import AmscrError

    rclpy.init(args=None if args is None else list(args))
    node = None
    status = 0
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except AmscrError as err:
        print(f"{getattr(factory, '__name__', 'node')}: error: {err}", flush=True)
        status = 2
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def camera_parameters(node: Node, *, robot_width_mm: float = 1.0, fps: float = 30.0) -> Any:
    """Declare the read-only camera parameters.

    Their defaults are those of :data:`~amscr_ros.rig.camera.DEFAULT_CAMERA`. Shared by
    rig_sim and the tracker so that both describe the camera with the same names and
    defaults. Returns the validated :class:`CameraSpec` (CameraError if not).
    """
    from amscr_ros.rig.camera import DEFAULT_CAMERA, CameraSpec

    d = DEFAULT_CAMERA
    f, i = float_param, int_param
    return CameraSpec(
        width_px=i(
            node, "width_px", d.width_px, "image width, px", low=16, high=10000, read_only=True
        ),
        height_px=i(
            node, "height_px", d.height_px, "image height, px", low=16, high=10000, read_only=True
        ),
        fps=fps,
        px_per_mm=f(
            node,
            "px_per_mm",
            d.px_per_mm,
            "scale in the robot plane, px/mm",
            low=1e-3,
            high=1000.0,
            read_only=True,
        ),
        base_u_px=f(
            node,
            "base_u_px",
            d.base_u_px,
            "column of the clamp exit, px",
            low=0.0,
            high=10000.0,
            read_only=True,
        ),
        base_v_px=f(
            node,
            "base_v_px",
            d.base_v_px,
            "row of the clamp exit, px",
            low=0.0,
            high=10000.0,
            read_only=True,
        ),
        focal_px=f(
            node,
            "focal_px",
            d.focal_px,
            "pinhole focal length, px",
            low=1e-3,
            high=1e6,
            read_only=True,
        ),
        robot_width_mm=f(
            node,
            "robot_width_mm",
            robot_width_mm,
            "in-plane width of the robot, mm",
            low=1e-3,
            high=10.0,
            read_only=True,
        ),
        clamp_length_mm=f(
            node,
            "clamp_length_mm",
            d.clamp_length_mm,
            "clamped length drawn below the exit, mm",
            low=0.0,
            high=100.0,
            read_only=True,
        ),
        clamp_block_width_mm=f(
            node,
            "clamp_block_width_mm",
            d.clamp_block_width_mm,
            "clamp block width, mm",
            low=1e-3,
            high=100.0,
            read_only=True,
        ),
        clamp_block_length_mm=f(
            node,
            "clamp_block_length_mm",
            d.clamp_block_length_mm,
            "clamp block length, mm",
            low=1e-3,
            high=100.0,
            read_only=True,
        ),
        background_grey=i(
            node,
            "background_grey",
            d.background_grey,
            "background grey level",
            low=0,
            high=255,
            read_only=True,
        ),
        robot_grey=i(
            node, "robot_grey", d.robot_grey, "robot grey level", low=0, high=255, read_only=True
        ),
        clamp_grey=i(
            node,
            "clamp_grey",
            d.clamp_grey,
            "clamp block grey level",
            low=0,
            high=255,
            read_only=True,
        ),
    )


def publish(node: Node, publisher: Any, msg: Any) -> bool:
    """Publish ``msg`` unless the node's context is shutting down; True if published.

    A timer or subscription callback that is running when Ctrl-C / SIGTERM shuts the
    context down would otherwise fail with "publisher's context is invalid" and turn a
    clean stop into a traceback. Any failure while the context is still valid is raised.
    """
    if not node.context.ok():
        return False
    try:
        publisher.publish(msg)
    except Exception:
        if node.context.ok():
            raise
        return False
    return True
