"""Node ``tracker``: camera frames -> tip measurements.

A thin adapter around :func:`amscr_ros.vision.tip.measure_tip`.

Topics
------
- subscribes ``camera/image_raw`` (sensor_msgs/Image, sensor-data QoS): 8-bit mono,
  BGR(A) or RGB(A) frames.
- if ``compressed`` is true, also subscribes ``/camera/image_raw/compressed``
  (sensor_msgs/CompressedImage, sensor-data QoS, decoded with ``cv2.imdecode``; e.g. a
  replayed bag of compressed frames). Every frame received on either topic is measured.
- if ``use_camera_info`` is true, subscribes ``camera/camera_info`` and takes the image
  size, the focal length (K[0]) and the lens distortion D from it (the tip is then
  undistorted); the scale and the clamp pose come from the parameters, which must match
  the camera's (rig_sim's parameters of the same names).
- publishes ``tracker/tip`` (amscr_msgs/TipMeasurement, reliable), one per frame, with
  the frame's header (so its stamp is the camera's). A frame that cannot be used (unknown
  encoding, wrong size, empty, undecodable, no robot found...) gives ``valid = false``
  with the reason; the node never raises on a frame.

Parameters
----------
Declared from :data:`SPECS` (see docs/parameters.md). Read-only: the camera geometry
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
from amscr_ros.vision.tip import TipResult, TrackerOptions, measure_tip

NODE_NAME = "tracker"
COMPRESSED_IMAGE = topics.CAMERA_IMAGE + "/compressed"
"""image_transport's name of the compressed frames."""

_DEFAULT_OPTIONS = TrackerOptions()
OPTION_SPECS: tuple[ParamSpec, ...] = specs_of(TrackerOptions)
"""The tracker options as parameters (may change at run time): TrackerOptions' own specs,
so the node and :class:`~amscr_ros.vision.tip.TrackerOptions` share one set of ranges.
``expected_length_mm`` 0 means no length check."""
SPECS: tuple[ParamSpec, ...] = (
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
"""The node's parameters: the camera geometry (CameraSpec's, read-only), the camera-info
and compressed switches (read-only) and the tracker options."""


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
        self._base_camera = common.camera_from(values)
        self.camera = self._base_camera
        use_info, compressed = values["use_camera_info"], values["compressed"]
        self._option_values = {spec.name: values[spec.name] for spec in OPTION_SPECS}
        self._distortion: tuple[float, ...] | None = None
        self.options = self._make_options(self._option_values)  # TrackerOptionsError if invalid
        self._previous_tip: float | None = None
        self._info_key: tuple[Any, ...] | None = None
        self.frames = 0
        self.invalid = 0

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
        self.get_logger().info(
            f"tracker: {self.camera.width_px} x {self.camera.height_px} px "
            f"at {self.camera.px_per_mm:g} px/mm"
            f"{', camera_info' if use_info else ''}"
            f"{', compressed frames too' if compressed else ''}"
        )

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
            self.options = self._make_options(self._option_values)

    # -- callbacks --------------------------------------------------------------------
    def _on_camera_info(self, msg: CameraInfo) -> None:
        d = tuple(float(v) for v in msg.d)
        key = (int(msg.width), int(msg.height), float(msg.k[0]), d)
        if key == self._info_key:
            return
        self._info_key = key
        try:
            camera = dataclasses.replace(
                self._base_camera, width_px=key[0], height_px=key[1], focal_px=key[2]
            )
            distortion = d[:5] if len(d) >= 4 and any(d) else None
            self._distortion = distortion
            options = self._make_options(self._option_values)
        except (AmscrError, TypeError, ValueError) as err:
            self._distortion = self.options.distortion
            self.get_logger().warning(
                f"ignoring camera_info ({key[0]} x {key[1]} px, f {key[2]:g} px, D {d}): {err}"
            )
            return
        self.camera, self.options = camera, options
        self.get_logger().info(
            f"camera_info: {camera.width_px} x {camera.height_px} px, f = {camera.focal_px:g} px, "
            f"distortion {distortion if distortion else 'none'}"
        )

    def _on_image(self, msg: Image) -> None:
        image, why = convert.image_array(msg)
        self._measure(image, why, msg.header)

    def _on_compressed(self, msg: CompressedImage) -> None:
        image, why = convert.compressed_image_array(msg)
        self._measure(image, why, msg.header)

    def _measure(self, image: np.ndarray | None, why: str, header: Any) -> None:
        self.frames += 1
        if image is None:
            result = TipResult(False, why)
        else:
            try:
                result = measure_tip(
                    image,
                    self.camera,
                    previous_tip_angle_rad=self._previous_tip,
                    options=self.options,
                )
            except Exception as err:  # noqa: BLE001 - a frame must never stop the tracker
                result = TipResult(False, f"tracker error: {type(err).__name__}: {err}")
        if result.valid:
            self._previous_tip = float(result.tip_angle_rad)
        else:
            self.invalid += 1
            self.get_logger().warning(f"invalid frame: {result.reason}", throttle_duration_sec=2.0)
        common.publish(self, self._pub, convert.tip_measurement(result, header))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros tracker``."""
    return common.run_node(TrackerNode, args)


__all__ = ["COMPRESSED_IMAGE", "OPTION_SPECS", "SPECS", "TrackerNode", "main"]

if __name__ == "__main__":
    raise SystemExit(main())
