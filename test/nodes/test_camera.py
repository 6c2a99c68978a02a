"""The camera node (issue 11): Image and CameraInfo from a video file, a folder, a device.

The frames come from files the tests write (an MJPG .avi of known grey levels or colour,
PNG folders); a device that goes away is a stand-in source that raises SourceLost. No
test asserts timing: rates are checked as the timer's period, deliveries by content.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.bringup import NodeSpec  # noqa: E402
from amscr_ros.nodes import camera as camera_module  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.camera import STILL_RATE_HZ, CameraNode, to_encoding  # noqa: E402
from amscr_ros.vision.calibration import CameraCalibration, save_calibration  # noqa: E402
from amscr_ros.vision.errors import SourceError, SourceLost  # noqa: E402
from amscr_ros.vision.sources import SourceFrame  # noqa: E402

pytestmark = pytest.mark.ros

W, H = 160, 120
FPS = 25.0
GREYS = (20, 60, 100, 140, 180, 220)  # one level per frame of the test video
BGR = (200, 90, 30)
JPEG_TOL = 8  # grey levels: MJPG is lossy
DEEP = QoSProfile(depth=100)  # reliable, deep: the probe keeps every frame it gets


def write_video(path: Path, frames: Sequence[np.ndarray], fps: float = FPS) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (W, H))
    assert writer.isOpened()
    for img in frames:
        writer.write(img)
    writer.release()
    return path


def grey_video(path: Path) -> Path:
    return write_video(path, [np.full((H, W, 3), g, np.uint8) for g in GREYS])


def start(graph, *, on_finished=None, **values: Any) -> CameraNode:
    """A camera node (listened to by the probe, matched before it spins)."""
    graph.probe.listen(Image, topics.CAMERA_IMAGE, DEEP)
    graph.probe.listen(CameraInfo, topics.CAMERA_INFO, DEEP)
    node = CameraNode(
        context=graph.context,
        on_finished=on_finished or (lambda node: None),
        parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
    )
    graph.add(node)
    graph.wait_matched(node._pub_image)
    graph.wait_matched(node._pub_info)
    graph.start()
    return node


def pixels(msg: Image) -> np.ndarray:
    image, why = convert.image_array(msg)
    assert image is not None, why
    return image


def ns(msg: Any) -> int:
    return convert.ns_from_stamp(msg.header.stamp)


def test_a_video_file_gives_mono8_images_and_camera_info(graph, tmp_path: Path) -> None:
    video = grey_video(tmp_path / "grey.avi")
    ended: list[CameraNode] = []
    node = start(
        graph, on_finished=ended.append, source=str(video), frame_id="lab_cam", rate_hz=50.0
    )
    graph.wait_for(lambda: ended, what="the end of the video")
    assert node.state == "ended" and node.published == len(GREYS) and node.source is None
    probe = graph.probe
    images = graph.wait_for(
        lambda: (got := probe.got(topics.CAMERA_IMAGE)) and len(got) == len(GREYS) and got,
        what="every frame",
    )
    for msg, grey in zip(images, GREYS, strict=True):
        assert (msg.width, msg.height, msg.encoding, msg.step) == (W, H, "mono8", W)
        assert msg.header.frame_id == "lab_cam"
        assert abs(float(pixels(msg).mean()) - grey) < JPEG_TOL
    stamps = [ns(m) for m in images]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)  # capture times
    infos = graph.wait_for(
        lambda: (got := probe.got(topics.CAMERA_INFO)) and len(got) == len(GREYS) and got,
        what="a camera_info per frame",
    )
    info = infos[0]
    assert (info.width, info.height, info.header.frame_id) == (W, H, "lab_cam")
    assert info.distortion_model == "plumb_bob" and list(info.d) == [0.0] * 5
    np.testing.assert_allclose(
        info.k, [800.0, 0.0, (W - 1) / 2, 0.0, 800.0, (H - 1) / 2, 0.0, 0.0, 1.0]
    )
    assert [ns(m) for m in infos] == stamps  # each info carries its image's stamp


def test_bgr8_and_the_calibration_give_colour_frames_and_its_intrinsics(
    graph, tmp_path: Path
) -> None:
    video = write_video(tmp_path / "colour.avi", [np.full((H, W, 3), BGR, np.uint8)] * 3)
    k = ((500.0, 0.0, 81.0), (0.0, 501.0, 58.0), (0.0, 0.0, 1.0))
    d = (-0.12, 0.02, 0.001, -0.002, 0.0)
    cal = CameraCalibration(
        width_px=W,
        height_px=H,
        camera_matrix=k,
        distortion=d,
        base_u_px=80.0,
        base_v_px=100.0,
        roll_deg=1.0,
        px_per_mm=4.0,
    )
    path = save_calibration(cal, tmp_path / "camera.yaml")
    start(graph, source=str(video), encoding="bgr8", calibration_file=str(path), loop=True)
    probe = graph.probe
    msg = graph.wait_for(lambda: probe.last(topics.CAMERA_IMAGE), what="a frame")
    assert (msg.width, msg.height, msg.encoding, msg.step) == (W, H, "bgr8", 3 * W)
    np.testing.assert_allclose(pixels(msg).reshape(-1, 3).mean(axis=0), BGR, atol=JPEG_TOL)
    info = graph.wait_for(lambda: probe.last(topics.CAMERA_INFO), what="camera_info")
    np.testing.assert_allclose(info.k, np.ravel(k))
    np.testing.assert_allclose(info.d, d)
    np.testing.assert_allclose(np.reshape(info.p, (3, 4))[:, :3], k)


def test_a_folder_is_published_in_name_order(graph, tmp_path: Path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    levels = (30, 130, 230)
    for i, g in enumerate(levels):  # written out of order: the names give the order
        cv2.imwrite(str(folder / f"frame_{2 - i:02d}.png"), np.full((H, W), g, np.uint8))
    (folder / "notes.txt").write_text("not an image")
    ended: list[CameraNode] = []
    node = start(graph, on_finished=ended.append, source=str(folder), rate_hz=40.0)
    graph.wait_for(lambda: ended, what="the end of the folder")
    assert node.kind == "folder" and node.published == len(levels)
    images = graph.wait_for(
        lambda: (got := graph.probe.got(topics.CAMERA_IMAGE)) and len(got) == 3 and got,
        what="the three images",
    )
    assert [int(pixels(m)[0, 0]) for m in images] == list(reversed(levels))  # lossless PNG


def test_loop_starts_the_file_again(graph, tmp_path: Path) -> None:
    video = grey_video(tmp_path / "grey.avi")
    ended: list[CameraNode] = []
    node = start(graph, on_finished=ended.append, source=str(video), loop=True, rate_hz=100.0)
    graph.wait_for(lambda: node.published >= 2 * len(GREYS) + 1, what="the video twice over")
    assert not ended and node.state == "streaming"
    got = graph.wait_for(
        lambda: (g := graph.probe.got(topics.CAMERA_IMAGE)) and len(g) > len(GREYS) and g,
        what="more frames than the file has",
    )
    means = [float(pixels(m).mean()) for m in got[: len(GREYS) + 1]]
    assert abs(means[len(GREYS)] - GREYS[0]) < JPEG_TOL  # after the last frame: the first


def test_rate_hz_sets_the_timer_and_zero_is_the_sources_own(graph, tmp_path: Path) -> None:
    video = grey_video(tmp_path / "grey.avi")
    still = tmp_path / "one.png"
    cv2.imwrite(str(still), np.full((H, W), 100, np.uint8))
    own = start(graph, source=str(video), loop=True)  # rate_hz 0: the video's 25 fps
    assert own.rate_hz == pytest.approx(FPS)
    assert own._timer.timer_period_ns == round(1e9 / FPS)
    given = graph.add(
        CameraNode(
            "camera_given",
            context=graph.context,
            on_finished=lambda node: None,
            parameter_overrides=[
                Parameter("source", value=str(video)),
                Parameter("rate_hz", value=7.5),
            ],
        )
    )
    assert given.rate_hz == 7.5 and given._timer.timer_period_ns == round(1e9 / 7.5)
    stills = graph.add(
        CameraNode(
            "camera_still",
            context=graph.context,
            on_finished=lambda node: None,
            parameter_overrides=[Parameter("source", value=str(still))],
        )
    )
    assert stills.rate_hz == STILL_RATE_HZ
    # at run time
    assert own.set_parameters([Parameter("rate_hz", value=12.0)])[0].successful
    assert own.rate_hz == 12.0 and own._timer.timer_period_ns == round(1e9 / 12.0)
    assert not own.set_parameters([Parameter("rate_hz", value=-1.0)])[0].successful
    assert not own.set_parameters([Parameter("loop", value=False)])[0].successful  # read-only


class FlakyDevice:
    """A stand-in device: ``frames`` frames, then lost; reopening fails ``refusals`` times."""

    kind = "device"
    nominal_fps = 30.0

    def __init__(self, name: str, frames: int) -> None:
        self.name = name
        self.frames = frames
        self.index = 0

    def read(self) -> SourceFrame | None:
        if self.index >= self.frames:
            raise SourceLost(f"device {self.name} stopped delivering frames")
        self.index += 1
        return SourceFrame(self.name, self.index - 1, np.full((H, W), 77, np.uint8), 0.0)

    def close(self) -> None:
        pass


def test_a_device_that_goes_away_is_reported_and_reopened(
    graph, monkeypatch: pytest.MonkeyPatch
) -> None:
    opened: list[FlakyDevice] = []
    refusals = [2]

    def fake_open(spec: str, *, loop: bool = False) -> FlakyDevice:
        if opened and refusals[0] > 0:
            refusals[0] -= 1
            raise SourceError(f"device {spec} cannot be opened")
        opened.append(FlakyDevice(spec, frames=3))
        return opened[-1]

    monkeypatch.setattr(camera_module, "open_source", fake_open)
    node = start(graph, source="/dev/video9", rate_hz=200.0, reconnect_s=0.05)
    status = graph.wait_for(
        lambda: node.state == "lost" and node.diagnostics.status(), what="the device lost"
    )
    assert status.level == bytes([common.Diagnostics.ERROR])
    assert "/dev/video9 lost" in status.message and "reopening every 0.05 s" in status.message
    graph.wait_for(lambda: node.reconnections >= 1, what="the device reopened")
    assert len(opened) >= 2 and refusals[0] == 0  # two refused attempts, then open again
    graph.wait_for(lambda: node.published >= 6, what="frames after reopening")


def test_to_encoding_converts_colour_and_grey() -> None:
    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 2] = 255  # red
    grey = to_encoding(bgr, "mono8")
    assert grey.shape == (4, 5) and int(grey[0, 0]) == round(0.299 * 255)
    assert to_encoding(grey, "bgr8").shape == (4, 5, 3)
    assert to_encoding(np.zeros((4, 5, 4), np.uint8), "bgr8").shape == (4, 5, 3)
    assert to_encoding(bgr, "bgr8") is not None and math.isfinite(float(grey.mean()))


@pytest.mark.timeout(240)
@pytest.mark.parametrize(
    ("what", "values", "needle"),
    [
        ("missing video", {"source": "{tmp}/nope.avi"}, "nope.avi does not exist"),
        ("empty folder", {"source": "{tmp}"}, "holds no images"),
        (
            "missing calibration",
            {"source": "{tmp}/grey.avi", "calibration_file": "{tmp}/cal.yaml"},
            "cal.yaml does not exist",
        ),
        ("bad encoding", {"source": "{tmp}/grey.avi", "encoding": "rgb16"}, "mono8, bgr8"),
    ],
)
def test_bad_parameters_exit_2_with_one_line(
    start_node, tmp_path: Path, what: str, values: dict[str, str], needle: str
) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    grey_video(empty.parent / "grey.avi")
    overrides = {
        k: v.format(tmp=empty if what == "empty folder" else tmp_path) for k, v in values.items()
    }
    proc = start_node(NodeSpec("camera", overrides=overrides))
    assert proc.wait_exit(timeout_s=120.0) == 2, proc.output()
    lines = proc.output().strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("camera: error: "), lines
    assert needle in lines[0], lines
