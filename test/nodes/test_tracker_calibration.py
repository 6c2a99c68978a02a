"""The tracker node with a camera calibration (issue 11): a rolled camera measured right.

A frame drawn by the lab renderer through a rolled camera (``camera_pose``) is measured
by the node within 1 deg of the true tip angle when the node reads a calibration made
from one zero-field frame of that camera; without it the angle is off by about the roll.
A camera_info that disagrees with the calibration does not change the measurement.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import TipMeasurement  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.tracker import TrackerNode  # noqa: E402
from amscr_ros.rig.camera import DEFAULT_CAMERA, arc_shape, camera_info, shape_from_angles  # noqa: E402
from amscr_ros.rig.camera_effects import CameraPose, Rod  # noqa: E402
from amscr_ros.rig.camera_scene import render_frame  # noqa: E402
from amscr_ros.vision.calibration import calibrate_zero_field, save_calibration  # noqa: E402

pytestmark = pytest.mark.ros

ROLL_DEG = 2.5
TIP_DEG = 60.0
TOL_DEG = 1.0  # the calibrated node against the truth
ROLL_TOL_DEG = 0.6  # how close the uncalibrated error is to the roll


def frames() -> tuple[np.ndarray, np.ndarray, float]:
    """The zero-field frame, a bent frame and its true tip angle (deg), rolled camera."""
    effects = [CameraPose(roll_deg=ROLL_DEG), Rod()]
    rng = np.random.default_rng(0)
    zero = render_frame(arc_shape(0.0, n=400), DEFAULT_CAMERA, effects, rng, 0.0)
    u = (np.arange(2000) + 0.5) / 2000
    shape = shape_from_angles(math.radians(TIP_DEG) * u**1.5)
    bent = render_frame(shape, DEFAULT_CAMERA, effects, rng, 0.0)
    assert zero is not None and bent is not None
    d = np.diff(shape, axis=0)
    want = math.degrees(float(np.unwrap(np.arctan2(-d[:, 0], d[:, 1]))[-1]))
    return zero, bent, want


def measure(graph, image: np.ndarray, label: str) -> TipMeasurement:
    """Publish ``image`` (again, until answered: best effort) and return its measurement."""
    probe = graph.probe
    pub = probe.node.create_publisher(Image, topics.CAMERA_IMAGE, common.SENSOR_QOS)
    graph.wait_matched(pub)
    msg = convert.image_mono8(image, convert.stamp_from_ns(1), frame_id=label)

    def answer() -> TipMeasurement | None:
        found = [m for m in probe.got(topics.TRACKER_TIP) if m.header.frame_id == label]
        if not found:
            pub.publish(msg)
        return found[0] if found else None

    return graph.wait_for(answer, what=f"measurement of the {label} frame")


def wrong_camera_info() -> CameraInfo:
    """A camera_info that disagrees with the calibration (focal length, distortion)."""
    info = camera_info(DEFAULT_CAMERA, distortion=(-0.2, 0.05, 0.0, 0.0, 0.0))
    info["k"] = np.array(info["k"], dtype=float)
    info["k"][0, 0] = info["k"][1, 1] = 400.0
    return convert.camera_info(info, convert.stamp_from_ns(0))


@pytest.mark.parametrize("calibrated", [True, False])
def test_a_rolled_camera_is_measured_through_the_calibration(
    graph, tmp_path: Path, calibrated: bool
) -> None:
    zero, bent, want_deg = frames()
    overrides = []
    if calibrated:
        path = save_calibration(calibrate_zero_field(zero), tmp_path / "camera.yaml")
        overrides = [Parameter("calibration_file", value=str(path))]
    tracker = graph.add(TrackerNode(context=graph.context, parameter_overrides=overrides))
    graph.probe.listen(TipMeasurement, topics.TRACKER_TIP, common.RELIABLE_QOS)
    graph.start()
    if calibrated:  # camera_info must not override the calibration's intrinsics
        info_pub = graph.probe.node.create_publisher(
            CameraInfo, topics.CAMERA_INFO, common.SENSOR_QOS
        )
        graph.wait_matched(info_pub)
        graph.wait_for(
            lambda: tracker._info_key is not None or info_pub.publish(wrong_camera_info()),
            what="camera_info received",
        )
    meas = measure(graph, bent, "bent")
    assert meas.valid, meas.reason
    error_deg = math.degrees(meas.tip_angle_rad) - want_deg
    if calibrated:
        assert abs(error_deg) < TOL_DEG, (math.degrees(meas.tip_angle_rad), want_deg)
        assert tracker.camera is tracker.calibration
        assert tracker.options.distortion is None  # the calibration's own lens
    else:
        assert abs(abs(error_deg) - ROLL_DEG) < ROLL_TOL_DEG, error_deg


def test_a_missing_calibration_file_is_bad_input(graph, tmp_path: Path) -> None:
    from amscr_ros.errors import InputError

    missing = tmp_path / "nope.yaml"
    with pytest.raises(InputError, match="does not exist"):
        TrackerNode(
            context=graph.context,
            parameter_overrides=[Parameter("calibration_file", value=str(missing))],
        )
