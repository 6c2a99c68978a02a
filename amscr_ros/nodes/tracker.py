"""Node ``tracker``: camera frames -> tip measurements.

A thin adapter around :class:`amscr_ros.vision.tracker.Tracker` (the code path of
``amscr track`` and of the tracker benchmark: a frame gives the same measurement live
and offline).

Camera geometry: which wins
---------------------------
- ``calibration_file`` given (a file of ``amscr camera-calibrate``,
  :func:`amscr_ros.vision.calibration.load_calibration`): the calibration is the camera.
  Its image size, intrinsics K, distortion D, clamp exit, roll and px/mm are used, and
  neither camera_info nor the camera parameters below change them (a camera_info whose
  size or focal length differ is reported once as a warning and otherwise ignored). The
  calibration also gives ``expected_length_mm`` (its free length, unless the parameter is
  0: no length check) and, with ``tip_cap`` ``auto``, the rod end it saw
  (:func:`amscr_ros.vision.tracker.options_for`).
- no calibration (``""``, the default): the camera parameters below, with the size,
  focal length and distortion of camera_info when ``use_camera_info`` is true.

Topics
------
- subscribes ``camera/image_raw`` (sensor_msgs/Image, sensor-data QoS): 8-bit mono,
  BGR(A) or RGB(A) frames.
- if ``compressed`` is true, also subscribes ``/camera/image_raw/compressed``
  (sensor_msgs/CompressedImage, sensor-data QoS, decoded with ``cv2.imdecode``; e.g. a
  replayed bag of compressed frames). Every frame received on either topic is measured.
- if ``use_camera_info`` is true, subscribes ``camera/camera_info``; without a
  calibration it takes the image size, the focal length (K[0]) and the lens distortion D
  from it (the tip is then undistorted); the scale and the clamp pose come from the
  parameters, which must match the camera's (rig_sim's parameters of the same names).
- publishes ``tracker/tip`` (amscr_msgs/TipMeasurement, reliable), one per frame, with
  the frame's header (so its stamp is the camera's). A frame that cannot be used (unknown
  encoding, wrong size, empty, undecodable, no robot found...) gives ``valid = false``
  with the reason; the node never raises on a frame.

Parameters
----------
Declared from :data:`SPECS` (see docs/parameters.md). Read-only: calibration_file ("":
none), the camera geometry
(width_px, height_px, px_per_mm, base_u_px, base_v_px, focal_px, robot_width_mm,
clamp_length_mm, clamp_block_width_mm, clamp_block_length_mm, grey levels; the fields,
defaults and ranges of :class:`amscr_ros.rig.camera.CameraSpec`), use_camera_info
(true), compressed (false). At run time: every field of
:class:`amscr_ros.vision.tip.TrackerOptions` but the distortion (step_mm,
refine_spacing_mm, fit_window_mm, chord_mm, expected_length_mm (0 = no check),
length_tolerance_mm, min_contrast, max_width_ratio, max_turn_deg, tip_cap), with its
defaults and ranges (:data:`OPTION_SPECS`); a change is also checked as a whole
TrackerOptions.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from amscr_msgs.msg import TipMeasurement
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from amscr_ros.bags import topics
from amscr_ros.errors import AmscrError
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParamSpec, replace_spec, specs_of
from amscr_ros.vision.calibration import CameraCalibration, load_calibration
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.result import TipResult
from amscr_ros.vision.tracker import Tracker

NODE_NAME = "tracker"
COMPRESSED_IMAGE = topics.CAMERA_IMAGE + "/compressed"
"""image_transport's name of the compressed frames."""

_DEFAULT_OPTIONS = TrackerOptions()
OPTION_SPECS: tuple[ParamSpec, ...] = specs_of(TrackerOptions)
"""The tracker options as parameters (may change at run time): TrackerOptions' own specs,
so the node and :class:`~amscr_ros.vision.tip.TrackerOptions` share one set of ranges.
``expected_length_mm`` 0 means no length check."""
CALIBRATION_FILE = ParamSpec(
    "calibration_file",
    "",
    "camera calibration (YAML of amscr camera-calibrate): it wins over camera_info and the "
    "camera parameters; empty: none",
)
SPECS: tuple[ParamSpec, ...] = (
    CALIBRATION_FILE,
    ParamSpec(
        "use_camera_info",
        True,
        "take size, focal length and distortion from camera_info",
    ),
    ParamSpec("compressed", False, f"also measure frames from {COMPRESSED_IMAGE}"),
    *common.camera_specs(),
    *(
        replace_spec(
            OPTION_SPECS, "expected_length_mm", default=_DEFAULT_OPTIONS.expected_length_mm or 0.0
        )
    ),
)
"""The node's parameters: the calibration file, the camera geometry (CameraSpec's,
read-only), the camera-info and compressed switches (read-only) and the tracker options."""


class TrackerNode(Node):
    """The ``tracker`` node (see the module docstring).

    Parameters
    ----------
    node_name : str
        Node name (default ``tracker``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        values = params.declare_parameters(self, SPECS)
        path = values["calibration_file"]
        # CalibrationError (bad input: one line, exit 2) for a missing or broken file
        self.calibration: CameraCalibration | None = load_calibration(path) if path else None
        self._base_camera: Any = (
            self.calibration if self.calibration is not None else common.camera_from(values)
        )
        use_info, compressed = values["use_camera_info"], values["compressed"]
        self._option_values = {spec.name: values[spec.name] for spec in OPTION_SPECS}
        self._distortion: tuple[float, ...] | None = None
        # TrackerOptionsError if invalid
        self.tracker = Tracker(self._base_camera, self._make_options(self._option_values))
        self._info_key: tuple[Any, ...] | None = None
        self._frames = 0
        self._invalid = 0

        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self._pub = self.create_publisher(
            TipMeasurement, topics.TRACKER_TIP, common.publisher_qos(topics.TRACKER_TIP)
        )
        self.create_subscription(
            Image,
            topics.CAMERA_IMAGE,
            self._on_image,
            common.subscription_qos(topics.CAMERA_IMAGE),
        )
        if compressed:
            self.create_subscription(
                CompressedImage,
                COMPRESSED_IMAGE,
                self._on_compressed,
                common.subscription_qos(topics.CAMERA_IMAGE),
            )
        if use_info:
            self.create_subscription(
                CameraInfo,
                topics.CAMERA_INFO,
                self._on_camera_info,
                common.subscription_qos(topics.CAMERA_INFO),
            )
        cal = self.calibration
        self.get_logger().info(
            f"tracker: {self.camera.width_px} x {self.camera.height_px} px "
            f"at {self.camera.px_per_mm:g} px/mm"
            + (
                f", calibration {path} (roll {cal.roll_deg:+.3f} deg; it wins over camera_info)"
                if cal is not None
                else (", camera_info" if use_info else "")
            )
            + (", compressed frames too" if compressed else "")
        )

    @property
    def camera(self) -> Any:
        """The camera the frames are measured with (a calibration or a CameraSpec)."""
        return self.tracker.camera

    @property
    def options(self) -> TrackerOptions:
        """The options in use (completed by the calibration, if any)."""
        return self.tracker.options

    @property
    def frames(self) -> int:
        """Frames received (measured or not)."""
        return self._frames

    @property
    def invalid(self) -> int:
        """Frames that gave no valid measurement."""
        return self._invalid

    def _retrack(self, camera: Any, options: TrackerOptions) -> None:
        """A tracker of ``camera`` with ``options`` that keeps what earlier frames told it."""
        tracker = Tracker(camera, options)
        tracker.previous_tip_angle_rad = self.tracker.previous_tip_angle_rad
        self.tracker = tracker

    # -- options ----------------------------------------------------------------------
    def _make_options(self, values: dict[str, Any]) -> TrackerOptions:
        return dataclasses.replace(_DEFAULT_OPTIONS, distortion=self._distortion, **values)

    def _validate_parameters(self, params: Sequence[Any]) -> SetParametersResult:
        values = dict(self._option_values)
        for p in params:
            if p.name in values:
                values[p.name] = p.value
        try:
            self._make_options(values)
        except (AmscrError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params: Sequence[Any]) -> None:
        changed = False
        for p in params:
            if p.name in self._option_values:
                self._option_values[p.name] = p.value
                changed = True
        if changed:
            self._retrack(self.camera, self._make_options(self._option_values))

    # -- callbacks --------------------------------------------------------------------
    def _on_camera_info(self, msg: CameraInfo) -> None:
        d = tuple(float(v) for v in msg.d)
        key = (int(msg.width), int(msg.height), float(msg.k[0]), d)
        if key == self._info_key:
            return
        self._info_key = key
        if self.calibration is not None:
            self._check_info_against_calibration(key)
            return
        try:
            camera = dataclasses.replace(
                self._base_camera, width_px=key[0], height_px=key[1], focal_px=key[2]
            )
            distortion = d[:5] if len(d) >= 4 and any(d) else None
            self._distortion = distortion
            options = self._make_options(self._option_values)
            self._retrack(camera, options)
        except (AmscrError, TypeError, ValueError) as err:
            self._distortion = self.options.distortion
            self.get_logger().warning(
                f"ignoring camera_info ({key[0]} x {key[1]} px, f {key[2]:g} px, D {d}): {err}"
            )
            return
        self.get_logger().info(
            f"camera_info: {camera.width_px} x {camera.height_px} px, f = {camera.focal_px:g} px, "
            f"distortion {distortion if distortion else 'none'}"
        )

    def _check_info_against_calibration(self, key: tuple[Any, ...]) -> None:
        """Warn when camera_info disagrees with the calibration (which still wins)."""
        cal = self.calibration
        assert cal is not None
        same_size = (key[0], key[1]) == (cal.width_px, cal.height_px)
        if same_size and math.isclose(key[2], cal.focal_px, rel_tol=1e-3):
            return
        self.get_logger().warning(
            f"camera_info ({key[0]} x {key[1]} px, f {key[2]:g} px) differs from the "
            f"calibration ({cal.width_px} x {cal.height_px} px, f {cal.focal_px:g} px): "
            "using the calibration"
        )

    def _on_image(self, msg: Image) -> None:
        image, why = convert.image_array(msg)
        self._measure(image, why, msg.header)

    def _on_compressed(self, msg: CompressedImage) -> None:
        image, why = convert.compressed_image_array(msg)
        self._measure(image, why, msg.header)

    def _measure(self, image: np.ndarray | None, why: str, header: Any) -> None:
        self._frames += 1
        if image is None:
            result = TipResult(False, why)
        else:
            try:
                result = self.tracker.measure(image)
            except Exception as err:  # noqa: BLE001 - a frame must never stop the tracker
                result = TipResult(False, f"tracker error: {type(err).__name__}: {err}")
        if not result.valid:
            self._invalid += 1
            self.get_logger().warning(f"invalid frame: {result.reason}", throttle_duration_sec=2.0)
        common.publish(self, self._pub, convert.tip_measurement(result, header))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros tracker``."""
    return common.run_node(TrackerNode, args)


__all__ = ["CALIBRATION_FILE", "COMPRESSED_IMAGE", "OPTION_SPECS", "SPECS", "TrackerNode", "main"]

if __name__ == "__main__":
    raise SystemExit(main())
