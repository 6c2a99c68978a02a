"""Node ``camera``: a real camera (or a recording of one) -> Image and CameraInfo.

A thin adapter around :func:`amscr_ros.vision.sources.open_source` (frames from a V4L2
device, a video file, one image or a folder of images, through OpenCV). On the simulated
rig ``rig_sim`` is the camera; this node is for the lab (it publishes the same topics).

Topics
------
- publishes ``camera/image_raw`` (sensor_msgs/Image, ``encoding`` mono8 or bgr8; a colour
  frame is converted with ``cv2.cvtColor``) and ``camera/camera_info``
  (sensor_msgs/CameraInfo, same stamp), both with the sensor publisher QoS
  (:func:`amscr_ros.nodes.common.publisher_qos`), frame ``frame_id``. The stamp is the
  node clock when the frame was read (capture time, not the time in the video).
- CameraInfo: with ``calibration_file`` (a file of ``amscr camera-calibrate``), its size,
  K and D; without, the frame's size, K a pinhole of ``focal_px`` centred in the image,
  D zero (plumb_bob). A frame whose size differs from the calibration's is reported (a
  warning, once, and WARN in the diagnostics) and published with the calibration's info.

Rate
----
A timer reads and publishes one frame per tick: ``rate_hz``, or with 0 the source's own
rate (the video's or the device's frames per second; :data:`STILL_RATE_HZ` for images and
folders, or a video that does not say). Reading a device blocks until its next frame.

Ends and losses
---------------
- a file (video, image, folder) that ends: with ``loop`` it starts again; without, the
  node logs one line, stops publishing and ends (exit 0; ``on_finished``).
- a device that stops delivering frames (unplugged, driver gone): one ERROR line in the
  log, ERROR in the diagnostics, and an attempt to reopen it every ``reconnect_s``
  (one line when it is back).
- bad parameters (a missing file, an empty folder, a device that cannot be opened at
  start, a broken calibration file): one line, exit 2.

Diagnostics (``camera: <source>``, once a second): frames against the rate, the source's
state (``streaming``, ``lost``, ``ended``), frames published, reconnections.

Parameters
----------
Declared from :data:`SPECS` (see docs/parameters.md). Read-only: source, loop, frame_id,
calibration_file, focal_px, encoding, reconnect_s. At run time: rate_hz.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from amscr_ros.bags import topics
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParamSpec
from amscr_ros.rig.camera import DEFAULT_CAMERA
from amscr_ros.vision.calibration import CameraCalibration, default_matrix, load_calibration
from amscr_ros.vision.errors import SourceError
from amscr_ros.vision.sources import FrameSource, SourceLost, open_source

NODE_NAME = "camera"
STILL_RATE_HZ = 10.0
"""Frames per second with ``rate_hz`` 0 for a source without a rate of its own (images,
folders, a video whose container gives none)."""
ENCODINGS = ("mono8", "bgr8")

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "source",
        "/dev/video0",
        "what to read: a V4L2 device (/dev/videoN or its index N), a video file, an image "
        "file or a folder of images (sorted by name)",
        nonempty=True,
    ),
    ParamSpec(
        "rate_hz",
        0.0,
        f"frames published per second; 0: the source's own rate ({STILL_RATE_HZ:g} Hz for "
        "images and folders)",
        unit="Hz",
        low=0.0,
        high=1000.0,
        read_only=False,
    ),
    ParamSpec("loop", False, "start a file (video, image, folder) again at its end"),
    ParamSpec("frame_id", "camera", "frame id of the Image and CameraInfo headers", nonempty=True),
    ParamSpec(
        "calibration_file",
        "",
        "camera calibration (YAML of amscr camera-calibrate) giving CameraInfo's size, K "
        "and D; empty: K from the frame size and focal_px, D zero",
    ),
    ParamSpec(
        "focal_px",
        DEFAULT_CAMERA.focal_px,
        "focal length of CameraInfo's K without a calibration",
        unit="px",
        low=0.0,
        low_open=True,
        high=1e6,
    ),
    ParamSpec("encoding", "mono8", "encoding of the published frames", choices=ENCODINGS),
    ParamSpec(
        "reconnect_s",
        1.0,
        "a device that stopped delivering frames is reopened this often",
        unit="s",
        low=0.05,
        high=60.0,
    ),
)
"""The node's parameters."""


def to_encoding(image: NDArray[np.uint8], encoding: str) -> NDArray[np.uint8]:
    """``image`` (mono, BGR or BGRA, as OpenCV reads it) as mono8 (H, W) or bgr8 (H, W, 3)."""
    channels = 1 if image.ndim == 2 else int(image.shape[2])
    if encoding == "mono8":
        codes = {1: None, 3: cv2.COLOR_BGR2GRAY, 4: cv2.COLOR_BGRA2GRAY}
    else:
        codes = {1: cv2.COLOR_GRAY2BGR, 3: None, 4: cv2.COLOR_BGRA2BGR}
    code = codes[channels]
    out = image.reshape(image.shape[:2]) if channels == 1 else image
    return np.ascontiguousarray(out if code is None else cv2.cvtColor(out, code))


def info_fields(
    width: int, height: int, k: Any, d: Sequence[float] | None = None
) -> dict[str, Any]:
    """The fields of CameraInfo (:func:`amscr_ros.nodes.convert.camera_info`'s dict)."""
    kk = np.asarray(k, dtype=np.float64).reshape(3, 3)
    dd = np.zeros(5)
    if d is not None:
        dd[: len(d)] = d
    return {
        "width": int(width),
        "height": int(height),
        "distortion_model": "plumb_bob",
        "d": dd,
        "k": kk,
        "r": np.eye(3),
        "p": np.hstack([kk, np.zeros((3, 1))]),
    }


def _quiet_opencv() -> None:
    """OpenCV's own log at ERROR only (a device that does not open logs WARN lines)."""
    logging = getattr(getattr(cv2, "utils", None), "logging", None)
    if logging is not None and hasattr(logging, "setLogLevel"):
        logging.setLogLevel(logging.LOG_LEVEL_ERROR)


def _shutdown_context(node: CameraNode) -> None:
    node.context.try_shutdown()


class CameraNode(Node):
    """The ``camera`` node (see the module docstring).

    Parameters
    ----------
    node_name : str
        Node name (default ``camera``).
    on_finished : callable, optional
        Called with the node when a file ended without ``loop`` (default: shut the
        node's context down, so that the process ends with status 0).
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).

    Raises
    ------
    SourceError
        The source cannot be opened (bad input).
    CalibrationError
        The calibration file is missing or broken (bad input).
    """

    def __init__(
        self,
        node_name: str = NODE_NAME,
        *,
        on_finished: Callable[[CameraNode], None] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(node_name, **kwargs)
        values = params.declare_parameters(self, SPECS)
        self.spec = str(values["source"])
        self.loop = bool(values["loop"])
        self.frame_id = str(values["frame_id"])
        self.encoding = str(values["encoding"])
        self.focal_px = float(values["focal_px"])
        self.reconnect_s = float(values["reconnect_s"])
        path = values["calibration_file"]
        self.calibration: CameraCalibration | None = load_calibration(path) if path else None
        self._on_finished = on_finished if on_finished is not None else _shutdown_context
        _quiet_opencv()  # its V4L2 warnings would add lines to our one-line errors
        self.source: FrameSource | None = open_source(self.spec, loop=self.loop)
        self.kind = self.source.kind
        self._nominal_fps = self.source.nominal_fps
        self.state = "streaming"
        self.published = 0
        self.reconnections = 0
        self._lost_ns: int | None = None
        self._size_warned = False
        self._infos: dict[tuple[int, int], dict[str, Any]] = {}
        self._closed = False

        self._pub_image = self.create_publisher(
            Image, topics.CAMERA_IMAGE, common.publisher_qos(topics.CAMERA_IMAGE)
        )
        self._pub_info = self.create_publisher(
            CameraInfo, topics.CAMERA_INFO, common.publisher_qos(topics.CAMERA_INFO)
        )
        self.rate_hz = self._rate_of(float(values["rate_hz"]))
        self._timer = self.create_timer(1.0 / self.rate_hz, self._on_timer)
        self._reconnect_timer: Any = None
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self.diagnostics = common.Diagnostics(self, name=self.spec, hardware_id=self.spec)
        self._frames = self.diagnostics.rate(
            "frames", self.rate_hz, expected=lambda: self.state == "streaming"
        )
        self.diagnostics.value("source", lambda: f"{self.kind} {self.state}")
        self.diagnostics.value("frames published", lambda: self.published)
        self.diagnostics.value("reconnections", lambda: self.reconnections)
        self.diagnostics.check(self._judge)
        own = "" if float(values["rate_hz"]) > 0 else " (its own rate)"
        geometry = (
            f"calibration {path}" if self.calibration is not None else f"f {self.focal_px:g} px"
        )
        self.get_logger().info(
            f"camera: {self.kind} {self.spec} at {self.rate_hz:g} Hz{own}, {self.encoding}, "
            f"frame {self.frame_id!r}, camera_info from {geometry}"
            + (", looping" if self.loop and self.kind != "device" else "")
        )

    # -- rate -------------------------------------------------------------------------
    def _rate_of(self, rate_hz: float) -> float:
        """The timer rate of a ``rate_hz`` parameter value (0: the source's own), Hz."""
        if rate_hz > 0:
            return rate_hz
        fps = self._nominal_fps
        return float(fps) if fps is not None and 0 < fps <= 1000 else STILL_RATE_HZ

    def _on_parameters_set(self, changed: Sequence[Any]) -> None:
        for p in changed:
            if p.name == "rate_hz":
                self.rate_hz = self._rate_of(float(p.value))
                self._timer.timer_period_ns = int(round(1e9 / self.rate_hz))
                self._frames.configured_hz = self.rate_hz

    # -- frames -----------------------------------------------------------------------
    def _on_timer(self) -> None:
        if self._closed or self.source is None:
            return
        try:
            frame = self.source.read()
        except SourceLost as err:
            self._lose(str(err))
            return
        except SourceError as err:  # e.g. an image of a folder removed or damaged since
            self.diagnostics.dropped("frames (unreadable)")
            self.get_logger().warning(f"skipping a frame: {err}", throttle_duration_sec=2.0)
            return
        now = self.get_clock().now()  # capture time
        if frame is None:
            self._end()
            return
        image = to_encoding(frame.image, self.encoding)
        stamp = now.to_msg()
        msg = convert.IMAGE_BUILDERS[self.encoding](image, stamp, self.frame_id)
        info = convert.camera_info(
            self._info(image.shape[1], image.shape[0]), stamp, self.frame_id
        )
        if common.publish(self, self._pub_image, msg):
            self.published += 1
            self._frames.tick()
        common.publish(self, self._pub_info, info)

    def _info(self, width: int, height: int) -> dict[str, Any]:
        """CameraInfo's fields for a frame of this size (cached)."""
        cal = self.calibration
        if cal is not None:
            if (width, height) != (cal.width_px, cal.height_px) and not self._size_warned:
                self._size_warned = True
                self.get_logger().warning(
                    f"frames of {width} x {height} px, but the calibration is for "
                    f"{cal.width_px} x {cal.height_px} px: camera_info is the calibration's"
                )
            width, height = cal.width_px, cal.height_px
        key = (width, height)
        info = self._infos.get(key)
        if info is None:
            if cal is not None:
                info = info_fields(width, height, cal.camera_matrix, cal.distortion)
            else:
                info = info_fields(width, height, default_matrix(width, height, self.focal_px))
            self._infos[key] = info
        return info

    def _end(self) -> None:
        """A file ended (without ``loop``): stop publishing, then ``on_finished``."""
        self.state = "ended"
        self._timer.cancel()
        self.get_logger().info(
            f"end of {self.kind} {self.spec} after {self.published} frames "
            "(loop is false): stopped publishing"
        )
        self._release()
        self._on_finished(self)

    # -- a device that went away ------------------------------------------------------
    def _lose(self, why: str) -> None:
        self.state = "lost"
        self._lost_ns = self.get_clock().now().nanoseconds
        self.get_logger().error(
            f"camera {self.spec} lost: {why}; reopening it every {self.reconnect_s:g} s"
        )
        self._release()
        if self._reconnect_timer is None:
            self._reconnect_timer = self.create_timer(self.reconnect_s, self._reopen)
        else:
            self._reconnect_timer.reset()

    def _reopen(self) -> None:
        if self._closed or self.source is not None:
            return
        try:
            source = open_source(self.spec, loop=self.loop)
        except SourceError:
            return  # still gone; the diagnostics say so
        self.source = source
        self.state = "streaming"
        self.reconnections += 1
        self._reconnect_timer.cancel()
        lost_s = (self.get_clock().now().nanoseconds - (self._lost_ns or 0)) * 1e-9
        self.get_logger().info(f"camera {self.spec} reopened after {lost_s:.1f} s")

    def _judge(self) -> tuple[int, str] | None:
        if self.state == "lost":
            lost_s = (self.get_clock().now().nanoseconds - (self._lost_ns or 0)) * 1e-9
            return common.Diagnostics.ERROR, (
                f"camera {self.spec} lost for {lost_s:.1f} s; reopening every "
                f"{self.reconnect_s:g} s"
            )
        if self.state == "ended":
            return common.Diagnostics.OK, f"end of {self.spec}: stopped publishing"
        if self._size_warned and self.calibration is not None:
            return common.Diagnostics.WARN, "frame size differs from the calibration's"
        return None

    # -- shutdown ---------------------------------------------------------------------
    def _release(self) -> None:
        if self.source is not None:
            self.source.close()
            self.source = None

    def close(self) -> None:
        """Stop publishing and release the source. Safe to call twice."""
        self._closed = True
        self._release()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros camera``."""
    return common.run_node(CameraNode, args)


__all__ = [
    "ENCODINGS",
    "SPECS",
    "STILL_RATE_HZ",
    "CameraNode",
    "info_fields",
    "main",
    "to_encoding",
]

if __name__ == "__main__":
    raise SystemExit(main())
