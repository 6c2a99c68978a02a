"""Topic names of the amscr_ros graph, their message types and their QoS kind.

This module is the single place where the topic names live: the nodes import the
constants from here (it imports nothing but the standard library, so a node does not pull
in rosbags or mcap by importing it), and the recorder and the offline tools use
:data:`DEFAULT_TOPICS` as the list of topics recorded by default.

=====================  =========================  ===========  ===============================
constant               topic                      QoS kind     message type
=====================  =========================  ===========  ===============================
FIELD_REQUEST          ``field/request``          reliable     amscr_msgs/FieldRequest
FIELD_APPLIED          ``field/applied``          reliable     amscr_msgs/FieldState
COIL_CURRENTS          ``coils/currents``         reliable     amscr_msgs/CoilCurrents
TRUE_POSTURE           ``rig/true_posture``       reliable     amscr_msgs/Posture
CAMERA_IMAGE           ``camera/image_raw``       sensor_data  sensor_msgs/Image
CAMERA_INFO            ``camera/camera_info``     sensor_data  sensor_msgs/CameraInfo
TRACKER_TIP            ``tracker/tip``            reliable     amscr_msgs/TipMeasurement
PREDICTED_POSTURE      ``predictor/posture``      reliable     amscr_msgs/Posture
PREDICTOR_MARKER       ``predictor/marker``       reliable     visualization_msgs/Marker
EXPERIMENT_EVENTS      ``experiment/events``      reliable     amscr_msgs/ExperimentEvent
DIAGNOSTICS            ``diagnostics``            reliable     diagnostic_msgs/DiagnosticArray
=====================  =========================  ===========  ===============================

Every name is relative: it resolves in the namespace of the node that uses it, so
``--ros-args -r __ns:=/rig2`` (or the launch file's ``namespace:=/rig2``) moves the whole
rig, ``/rig2/field/request`` and so on; in the root namespace it is ``/field/request``.

QoS kinds (rig.md, REP 2003):

- ``"reliable"``: commands and states; published and subscribed keep last 10, reliable,
  volatile (the rclpy default profile);
- ``"sensor_data"``: sensor streams; published reliable, keep last 5, and subscribed with
  the sensor-data profile (best effort, keep last 5: ``rclpy.qos.qos_profile_sensor_data``),
  so a reliable subscriber gets every frame and a consumer never slows the camera.

Message types are written in the rosbag2 form ``package/msg/Name``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

QosKind = Literal["reliable", "sensor_data"]

QOS_RELIABLE: QosKind = "reliable"
QOS_SENSOR_DATA: QosKind = "sensor_data"
QOS_KINDS: tuple[QosKind, ...] = (QOS_RELIABLE, QOS_SENSOR_DATA)

FIELD_REQUEST = "field/request"
FIELD_APPLIED = "field/applied"
COIL_CURRENTS = "coils/currents"
TRUE_POSTURE = "rig/true_posture"
CAMERA_IMAGE = "camera/image_raw"
CAMERA_INFO = "camera/camera_info"
TRACKER_TIP = "tracker/tip"
PREDICTED_POSTURE = "predictor/posture"
PREDICTOR_MARKER = "predictor/marker"
EXPERIMENT_EVENTS = "experiment/events"
DIAGNOSTICS = "diagnostics"


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the graph.

    Attributes
    ----------
    name : str
        Topic name, relative (``field/request``; see the module docstring).
    msgtype : str
        Message type, rosbag2 form (``amscr_msgs/msg/FieldRequest``).
    qos : {"reliable", "sensor_data"}
        QoS kind of the publisher (see the module docstring).
    description : str
        One line for humans.
    """

    name: str
    msgtype: str
    qos: QosKind
    description: str = ""


DEFAULT_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(
        FIELD_REQUEST,
        "amscr_msgs/msg/FieldRequest",
        QOS_RELIABLE,
        "requested uniform field (magnitude A/m, direction rad)",
    ),
    TopicSpec(
        FIELD_APPLIED,
        "amscr_msgs/msg/FieldState",
        QOS_RELIABLE,
        "field produced by the coils, from the measured currents",
    ),
    TopicSpec(
        COIL_CURRENTS,
        "amscr_msgs/msg/CoilCurrents",
        QOS_RELIABLE,
        "requested, commanded and measured coil currents (A), driver state",
    ),
    TopicSpec(
        TRUE_POSTURE,
        "amscr_msgs/msg/Posture",
        QOS_RELIABLE,
        "posture of the simulated robot (simulated rig only)",
    ),
    TopicSpec(
        CAMERA_IMAGE, "sensor_msgs/msg/Image", QOS_SENSOR_DATA, "top-view camera frames, mono8"
    ),
    TopicSpec(
        CAMERA_INFO,
        "sensor_msgs/msg/CameraInfo",
        QOS_SENSOR_DATA,
        "camera intrinsics and distortion",
    ),
    TopicSpec(
        TRACKER_TIP,
        "amscr_msgs/msg/TipMeasurement",
        QOS_RELIABLE,
        "tip angle and position measured from each frame",
    ),
    TopicSpec(
        PREDICTED_POSTURE,
        "amscr_msgs/msg/Posture",
        QOS_RELIABLE,
        "equilibrium posture predicted by the energy model",
    ),
    TopicSpec(
        PREDICTOR_MARKER,
        "visualization_msgs/msg/Marker",
        QOS_RELIABLE,
        "predicted centreline as a line strip for RViz / Foxglove",
    ),
    TopicSpec(
        EXPERIMENT_EVENTS,
        "amscr_msgs/msg/ExperimentEvent",
        QOS_RELIABLE,
        "phase markers of a scripted sweep",
    ),
    TopicSpec(
        DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", QOS_RELIABLE, "node diagnostics"
    ),
)
"""The topics the recorder records by default, in graph order."""

TOPICS: Mapping[str, TopicSpec] = MappingProxyType({spec.name: spec for spec in DEFAULT_TOPICS})
""":data:`DEFAULT_TOPICS` by topic name (read-only)."""


def topic_spec(name: str) -> TopicSpec:
    """Return the :class:`TopicSpec` of a default topic.

    Raises
    ------
    KeyError
        ``name`` is not one of the default topics; the message lists them.
    """
    try:
        return TOPICS[name]
    except KeyError:
        known = ", ".join(TOPICS)
        raise KeyError(f"unknown topic {name!r}; the default topics are: {known}") from None
