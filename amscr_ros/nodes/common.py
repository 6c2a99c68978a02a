"""What every node shares: the Jazzy ``main()`` runner, QoS profiles, the camera parameters.

Parameters are declared from specs with :mod:`amscr_ros.nodes.params`.

Nodes are thin adapters: message -> arrays -> core -> message. This module and
:mod:`amscr_ros.nodes.convert` are the only places that know rclpy idioms shared by all.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from amscr_ros.bags.topics import QOS_SENSOR_DATA, TOPICS
from amscr_ros.params import ParamSpec, specs_of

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


def camera_specs(*, fps: bool = False) -> tuple[ParamSpec, ...]:
    """The camera parameters of rig_sim and the tracker: :class:`CameraSpec`'s fields.

    Their ranges and defaults are :class:`~amscr_ros.rig.camera.CameraSpec`'s
    ``spec_field`` metadata, so both nodes describe the camera with the same names,
    defaults and ranges. Read-only; ``fps`` (may change at run time) only if asked for.
    """
    from amscr_ros.rig.camera import CameraSpec

    specs = []
    for spec in specs_of(CameraSpec):
        if spec.name == "fps":
            if fps:
                specs.append(dataclasses.replace(spec, read_only=False))
        else:
            specs.append(spec)
    return tuple(specs)


def camera_from(values: Mapping[str, Any], **fields: Any) -> Any:
    """The :class:`~amscr_ros.rig.camera.CameraSpec` of declared camera parameter values.

    ``fields`` are set directly (e.g. ``fps`` on the tracker, which has no such
    parameter). Raises CameraError (one line) when the fields disagree with each other.
    """
    from amscr_ros.rig.camera import CameraSpec

    names = {spec.name for spec in specs_of(CameraSpec)}
    kwargs = {k: v for k, v in values.items() if k in names}
    kwargs.update(fields)
    return CameraSpec(**kwargs)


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
