"""rig_sim on the scene ``lab_camera`` (issue 11): a lab's camera, calibrated, then tracked.

rig_sim draws its frames through the scene's render-stage effects (a rolled camera, a
flat-cut rod, graph paper, a backlight, noise). One zero-field frame of it calibrates the
camera (roll and scale recovered), and the tracker, through that calibration, measures
the bent robot within the issue's "wrong" bound (2 deg) of the true tip; the camera's
own ideal geometry (no calibration) is off by about the roll.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import CoilCurrents, Posture  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.rig_sim import RigSimNode  # noqa: E402
from amscr_ros.rig import DEFAULT_CAMERA, load_scene  # noqa: E402
from amscr_ros.rig.coils import in_plane_field, load_rig_config  # noqa: E402
from amscr_ros.vision import Tracker  # noqa: E402
from amscr_ros.vision.calibration import calibrate_zero_field  # noqa: E402

pytestmark = pytest.mark.ros

SCENE = "lab_camera"
ROLL_DEG = load_scene(SCENE).effects_in("camera")["camera_pose"].roll_deg
FIELD = 30_000.0
DIRECTIONS_DEG = (60.0, -120.0)
WRONG_DEG = 2.0  # the bound of a wrong frame; measured here: < 1 deg
ROLL_TOL_DEG = 0.1
K_INV = load_rig_config().calibration.inverse


def currents(node, phi_rad: float) -> CoilCurrents:
    msg = CoilCurrents()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.state = CoilCurrents.STATE_ENABLED
    i = K_INV @ in_plane_field(FIELD, phi_rad)
    msg.requested_a = msg.commanded_a = msg.measured_a = [float(v) for v in i]
    msg.saturation_scale = 1.0
    return msg


def frame_after(graph, t_ns: int) -> np.ndarray:
    """The first camera frame stamped after ``t_ns``."""
    msg = graph.wait_for(
        lambda: next(
            (m for m in graph.probe.got(topics.CAMERA_IMAGE) if convert.ns_from_stamp(m) > t_ns),
            None,
        ),
        timeout=30.0,
        what="a frame",
    )
    image, why = convert.image_array(msg)
    assert image is not None, why
    return image


def test_rig_sim_draws_the_lab_camera_and_the_calibrated_tracker_measures_it(graph) -> None:
    overrides = [
        Parameter("scene", value=SCENE),
        Parameter("fps", value=5.0),  # a lab frame takes ~70 ms to draw
        Parameter("driver_timeout_s", value=10.0),
    ]
    graph.add(RigSimNode(context=graph.context, parameter_overrides=overrides))
    probe = graph.probe
    probe.listen(Image, topics.CAMERA_IMAGE, common.SENSOR_QOS)
    probe.listen(Posture, topics.TRUE_POSTURE, common.RELIABLE_QOS)
    pub = probe.node.create_publisher(CoilCurrents, topics.COIL_CURRENTS, common.RELIABLE_QOS)
    graph.start()
    graph.wait_matched(pub)

    zero = frame_after(graph, 0)  # no currents yet: the straight robot
    cal = calibrate_zero_field(zero, source=f"rig_sim {SCENE}")
    assert cal.roll_deg == pytest.approx(-ROLL_DEG, abs=ROLL_TOL_DEG)  # the scene turns clockwise
    assert cal.px_per_mm == pytest.approx(DEFAULT_CAMERA.px_per_mm, rel=0.01)
    assert cal.rod_end in ("flat", "cut")
    calibrated, ideal = Tracker(cal), Tracker(DEFAULT_CAMERA)

    for deg in DIRECTIONS_DEG:
        phi = math.radians(deg)
        pub.publish(currents(probe.node, phi))
        posture = graph.wait_for(
            lambda phi=phi: next(
                (
                    p
                    for p in probe.got(topics.TRUE_POSTURE)
                    if abs(p.field_direction_rad - phi) < 1e-9
                ),
                None,
            ),
            what=f"the true posture at {deg} deg",
        )
        image = frame_after(graph, convert.ns_from_stamp(posture))
        true_deg = math.degrees(posture.tip_angle_rad)
        res = calibrated.measure(image)
        assert res.valid, res.reason
        assert abs(math.degrees(res.tip_angle_rad) - true_deg) < WRONG_DEG, (deg, true_deg)
        off = ideal.measure(image)
        if off.valid:  # the ideal geometry: off by about the roll
            assert abs(abs(math.degrees(off.tip_angle_rad) - true_deg) - ROLL_DEG) < 1.0
        probe.clear(topics.TRUE_POSTURE)
