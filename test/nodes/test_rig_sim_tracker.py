"""rig_sim + tracker on the ideal scene.

The tracked tip follows the true one; bad frames never stop the tracker.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import CoilCurrents, Posture, TipMeasurement  # noqa: E402
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file  # noqa: E402
from sensor_msgs.msg import CameraInfo, CompressedImage, Image  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.config_paths import config_path  # noqa: E402
from amscr_ros.model.response import respond  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.rig_sim import RigSimNode  # noqa: E402
from amscr_ros.nodes.tracker import COMPRESSED_IMAGE, TrackerNode  # noqa: E402
from amscr_ros.rig.camera import DEFAULT_CAMERA, arc_shape, render_robot  # noqa: E402
from amscr_ros.rig.coils import in_plane_field, load_rig_config  # noqa: E402
from amscr_ros.rig.robot_config import load_robot  # noqa: E402

pytestmark = pytest.mark.ros

FIELD = 30_000.0
TIP_TOL_RAD = math.radians(1.0)  # tracker against the true posture
TRUE_TIP_EXACT = 1e-9  # rig_sim's true posture against model.respond on the same directions
SWEEP_DEG = (0.0, 50.0, 100.0, 150.0, 100.0, 50.0, 0.0, -50.0, -100.0, -150.0)
K_INV = load_rig_config().calibration.inverse


def params(**values: object) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def currents_msg(node, phi_rad: float, magnitude: float = FIELD) -> CoilCurrents:
    msg = CoilCurrents()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.state = CoilCurrents.STATE_ENABLED
    i = K_INV @ in_plane_field(magnitude, phi_rad)
    msg.requested_a = msg.commanded_a = msg.measured_a = [float(v) for v in i]
    msg.saturation_scale = 1.0
    return msg


def ns(msg) -> int:
    return convert.ns_from_stamp(msg.header.stamp)


def test_tracker_follows_the_true_tip_through_a_sweep(graph) -> None:
    graph.add(
        RigSimNode(
            context=graph.context,
            # one currents message per step: no driver_timeout_s silence while the step waits
            parameter_overrides=params(fps=60.0, plant_rate_hz=200.0, driver_timeout_s=10.0),
        )
    )
    graph.add(TrackerNode(context=graph.context))
    probe = graph.probe
    probe.listen(Posture, topics.TRUE_POSTURE, common.RELIABLE_QOS)
    probe.listen(TipMeasurement, topics.TRACKER_TIP, common.RELIABLE_QOS)
    pub = probe.node.create_publisher(CoilCurrents, topics.COIL_CURRENTS, common.RELIABLE_QOS)
    graph.start()
    graph.wait_matched(pub)
    # before any current: the straight robot, tracked at 0
    tip = graph.wait_for(
        lambda: (m := probe.last(topics.TRACKER_TIP)) and m.valid and m, what="first valid tip"
    )
    assert abs(tip.tip_angle_rad) < TIP_TOL_RAD

    true_tips, tracked = [], []
    for deg in SWEEP_DEG:
        phi = math.radians(deg)
        pub.publish(currents_msg(probe.node, phi))
        # the first true posture at the new field, then the first frame rendered after it
        posture = graph.wait_for(
            lambda phi=phi: next(
                (
                    p
                    for p in probe.got(topics.TRUE_POSTURE)
                    if abs(p.field_direction_rad - phi) < 1e-9
                    and p.field_magnitude_a_per_m == pytest.approx(FIELD)
                ),
                None,
            ),
            what=f"true posture at {deg} deg",
        )
        meas = graph.wait_for(
            lambda posture=posture: next(
                (m for m in probe.got(topics.TRACKER_TIP) if ns(m) > ns(posture)), None
            ),
            what=f"tip measured after the posture at {deg} deg",
        )
        assert meas.valid, meas.reason
        assert meas.header.frame_id == "camera" and 0.0 < meas.confidence <= 1.0
        latest = probe.last(topics.TRUE_POSTURE)
        assert (
            latest.tip_angle_rad == posture.tip_angle_rad
        )  # ideal scene: nothing moves once settled
        assert abs(meas.tip_angle_rad - posture.tip_angle_rad) < TIP_TOL_RAD, (
            deg,
            meas.tip_angle_rad,
        )
        # the tip position agrees with the true centreline's end (mm)
        assert (
            math.hypot(
                meas.tip_x_mm - posture.shape_x_m[-1] * 1e3,
                meas.tip_y_mm - posture.shape_y_m[-1] * 1e3,
            )
            < 0.3
        )
        true_tips.append(posture.tip_angle_rad)
        tracked.append(meas.tip_angle_rad)
        probe.clear(topics.TRUE_POSTURE)
        probe.clear(topics.TRACKER_TIP)
    # the simulated robot is the model's robot on the same field history
    ref = respond(load_robot("conventional"), np.radians(SWEEP_DEG), FIELD).tip_rad
    np.testing.assert_allclose(true_tips, ref, atol=TRUE_TIP_EXACT)
    assert max(true_tips) > math.radians(100.0) and min(true_tips) < -math.radians(100.0)


def test_camera_info_follows_the_scene(graph, tmp_path: Path) -> None:
    scene = tmp_path / "cam.yaml"
    scene.write_text(
        "name: cam\nseed: 2\neffects:\n  camera:\n    lens_distortion: {k1: -0.1, p2: 0.001}\n"
    )
    graph.add(RigSimNode(context=graph.context, parameter_overrides=params(scene=str(scene))))
    probe = graph.probe
    probe.listen(Image, topics.CAMERA_IMAGE, common.SENSOR_QOS)
    probe.listen(CameraInfo, topics.CAMERA_INFO, common.SENSOR_QOS)
    graph.start()
    info = graph.wait_for(lambda: probe.last(topics.CAMERA_INFO), what="camera_info")
    image = graph.wait_for(lambda: probe.last(topics.CAMERA_IMAGE), what="image")
    assert info.distortion_model == "plumb_bob"
    np.testing.assert_allclose(info.d, [-0.1, 0.0, 0.0, 0.001, 0.0])
    np.testing.assert_allclose(info.k, [800.0, 0.0, 319.5, 0.0, 800.0, 239.5, 0.0, 0.0, 1.0])
    assert (info.width, info.height) == (640, 480) and info.header.frame_id == "camera"
    assert (image.width, image.height, image.encoding, image.step) == (640, 480, "mono8", 640)
    assert image.header.frame_id == "camera"
    assert {ns(m) for m in probe.got(topics.CAMERA_INFO)} & {
        ns(m) for m in probe.got(topics.CAMERA_IMAGE)
    }


def test_all_frames_dropped_publishes_postures_only(graph, tmp_path: Path) -> None:
    scene = tmp_path / "drop.yaml"
    scene.write_text("name: drop\neffects:\n  camera:\n    dropped_frames: {probability: 1.0}\n")
    graph.add(
        RigSimNode(context=graph.context, parameter_overrides=params(scene=str(scene), fps=100.0))
    )
    probe = graph.probe
    probe.listen(Image, topics.CAMERA_IMAGE, common.SENSOR_QOS)
    probe.listen(Posture, topics.TRUE_POSTURE, common.RELIABLE_QOS)
    graph.start()
    graph.wait_for(lambda: len(probe.got(topics.TRUE_POSTURE)) >= 30, what="30 postures")
    assert probe.got(topics.CAMERA_IMAGE) == []


def bad_frames() -> list[tuple[str, object]]:
    """(label, message) of frames the tracker cannot use."""
    stamp = convert.stamp_from_ns(0)
    good = render_robot(arc_shape(0.5))
    frames: list[tuple[str, object]] = []

    def raw(label, img=None, **fields):
        msg = convert.image_mono8(good if img is None else img, stamp)
        for k, v in fields.items():
            setattr(msg, k, v)
        frames.append((label, msg))

    raw("encoding", encoding="32FC1")
    raw("zero", height=0, width=0, step=0, data=[])
    raw("short", data=bytes(100))
    raw("size", np.full((100, 120), 220, np.uint8))
    raw("noise", np.random.default_rng(0).integers(0, 256, (480, 640), dtype=np.uint8))
    raw("black", np.zeros((480, 640), np.uint8))
    comp = CompressedImage()
    comp.header.stamp, comp.format = stamp, "jpeg"
    comp.data = bytes(np.random.default_rng(1).integers(0, 256, 500, dtype=np.uint8))
    frames.append(("undecodable", comp))
    empty = CompressedImage()
    empty.header.stamp, empty.format = stamp, "png"
    frames.append(("empty compressed", empty))
    return frames


def test_tracker_reports_unusable_frames_and_keeps_running(graph) -> None:
    tracker = graph.add(
        TrackerNode(context=graph.context, parameter_overrides=params(compressed=True))
    )
    probe = graph.probe
    probe.listen(TipMeasurement, topics.TRACKER_TIP, common.RELIABLE_QOS)
    pub_raw = probe.node.create_publisher(Image, topics.CAMERA_IMAGE, common.SENSOR_QOS)
    pub_comp = probe.node.create_publisher(CompressedImage, COMPRESSED_IMAGE, common.SENSOR_QOS)
    graph.start()
    graph.wait_matched(pub_raw)
    graph.wait_matched(pub_comp)

    def measure(label: str, msg) -> TipMeasurement:
        msg.header.frame_id = label  # to find the answer to this frame
        pub = pub_comp if isinstance(msg, CompressedImage) else pub_raw

        def answer():
            found = [m for m in probe.got(topics.TRACKER_TIP) if m.header.frame_id == label]
            if not found:
                pub.publish(msg)  # best effort: send again until it arrives
            return found[0] if found else None

        return graph.wait_for(answer, what=f"measurement of the {label} frame")

    reasons = {}
    for label, msg in bad_frames():
        meas = measure(label, msg)
        assert not meas.valid and meas.reason, label
        assert math.isnan(meas.tip_angle_rad) and meas.confidence == 0.0
        reasons[label] = meas.reason
    assert "encoding" in reasons["encoding"] and "empty" in reasons["zero"]
    assert "expected" in reasons["short"] and "shape" in reasons["size"]
    assert "decode" in reasons["undecodable"] and "empty" in reasons["empty compressed"]
    # still running: good frames, raw and compressed, are measured
    img = render_robot(arc_shape(1.2), DEFAULT_CAMERA)
    ok = measure("good", convert.image_mono8(img, convert.stamp_from_ns(1)))
    assert ok.valid and abs(ok.tip_angle_rad - 1.2) < TIP_TOL_RAD
    comp = CompressedImage()
    comp.format = "png"
    comp.data = cv2.imencode(".png", img)[1].tobytes()
    ok = measure("good png", comp)
    assert ok.valid and abs(ok.tip_angle_rad - 1.2) < TIP_TOL_RAD
    assert tracker.invalid >= len(reasons)


def test_tracker_options_are_validated_at_run_time(graph) -> None:
    tracker = graph.add(TrackerNode(context=graph.context))
    assert tracker.set_parameters(params(expected_length_mm=0.0))[0].successful
    assert tracker.options.expected_length_mm is None
    assert tracker.set_parameters(params(fit_window_mm=5.0))[0].successful
    assert tracker.options.fit_window_mm == 5.0
    assert not tracker.set_parameters(params(fit_window_mm=50.0))[0].successful
    assert not tracker.set_parameters(params(px_per_mm=5.0))[0].successful  # read-only


@pytest.mark.parametrize("node_cls, name", [(RigSimNode, "rig_sim"), (TrackerNode, "tracker")])
def test_config_files_declare_only_known_parameters(graph, node_cls, name) -> None:
    values = parameter_dict_from_yaml_file(
        str(config_path("nodes", f"{name}.yaml")), target_nodes=[name]
    )
    overrides = [Parameter.from_parameter_msg(msg) for msg in values.values()]
    node = graph.add(node_cls(context=graph.context, parameter_overrides=overrides))
    assert [n for n in values if not node.has_parameter(n)] == []
