"""Node ``rig_sim``: the simulated rig: coil currents -> field -> robot -> camera frames.

A thin adapter around :class:`amscr_ros.rig.plant.RobotPlant` and the camera renderer
(:func:`amscr_ros.rig.camera.render_robot` plus the scene's camera effects,
:func:`amscr_ros.rig.camera_effects.apply_camera_effects`).

Data path
---------
- subscribes ``coils/currents`` (amscr_msgs/CoilCurrents, reliable) and keeps the
  latest ``measured_a``. The field at the robot is ``K_true @ I_measured``: ``K_true``
  is the scene's true calibration (``calibration_mismatch``; the model K of rig.yaml
  when the scene has none). With the scene's ``current_noise`` the sensor noise therefore
  reaches the simulated field too (the amplifiers' true currents live in coil_driver's
  backend, which this node does not see).
- a plant timer at ``plant_rate_hz`` (default 100 Hz) moves the robot to the latest field
  (:meth:`RobotPlant.update`, node time in s) and publishes ``rig/true_posture``
  (amscr_msgs/Posture, reliable, stamp = the update time). A timer rather than one update
  per currents message, so that the robot keeps relaxing (scene effect ``relaxation``)
  while the currents stand still or stop, and so that the plant's cost does not follow
  the driver's rate. Before the first currents message the field is zero (straight robot).
- a camera timer at ``fps`` (default 30) renders the latest posture (its corner-free
  centreline, :meth:`amscr_ros.model.Robot.smooth_shape`), applies the scene's
  camera effects and publishes ``camera/image_raw`` (sensor_msgs/Image mono8, sensor-data
  QoS, frame ``camera``, stamp = the render time) and ``camera/camera_info`` (same stamp;
  D = the ``lens_distortion`` coefficients, else zeros). A dropped frame (``dropped_frames``)
  publishes neither.

Parameters
----------
Read-only: robot ("conventional": a name in config/robots or a YAML path), scene
("ideal"), rig_config ("" = config/rig.yaml), and the camera: width_px, height_px,
px_per_mm, base_u_px, base_v_px, focal_px, robot_width_mm (default: the robot's in-plane
thickness), clamp_length_mm, clamp_block_width_mm, clamp_block_length_mm,
background_grey, robot_grey, clamp_grey (see :class:`amscr_ros.rig.camera.CameraSpec`;
the tracker's geometry parameters must match). At run time: fps, plant_rate_hz.
Declared from :data:`SPECS` (ranges there; see docs/parameters.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from amscr_msgs.msg import CoilCurrents, Posture
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from amscr_ros.bags import topics
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParamSpec, replace_spec
from amscr_ros.rig import (
    PlantState,
    RobotPlant,
    SimulatedCoilBackend,
    apply_camera_effects,
    camera_info,
    distortion_coefficients,
    load_rig_config,
    load_robot,
    load_scene,
    render_robot,
)

NODE_NAME = "rig_sim"
CAMERA_FRAME = "camera"
CAMERA_RNG_STREAM = "camera"
"""The scene's random stream of the camera effects (noise, drops)."""

ROBOT = ParamSpec(
    "robot", "conventional", "robot: a name in config/robots or a YAML path", nonempty=True
)
SPECS: tuple[ParamSpec, ...] = (
    ROBOT,
    ParamSpec("scene", "ideal", "scene of the simulated rig (name or YAML path)", nonempty=True),
    ParamSpec(
        "rig_config",
        "",
        "rig calibration (YAML) for the model K; empty: the package's config/rig.yaml",
    ),
    ParamSpec(
        "plant_rate_hz",
        100.0,
        "rate of robot updates and /rig/true_posture",
        unit="Hz",
        low=1.0,
        high=2000.0,
        read_only=False,
    ),
    *common.camera_specs(fps=True),
)
"""The node's parameters: robot, scene, rig file, rates and the camera (CameraSpec's);
``robot_width_mm`` defaults to the robot's in-plane thickness."""


class RigSimNode(Node):
    """The ``rig_sim`` node (see the module docstring).

    Parameters
    ----------
    node_name : str
        Node name (default ``rig_sim``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        robot = load_robot(params.initial_value(self, ROBOT))
        specs = replace_spec(SPECS, "robot_width_mm", default=robot.params.thickness_m * 1e3)
        values = params.declare_parameters(self, specs)
        fps, plant_rate = values["fps"], values["plant_rate_hz"]
        self.scene = load_scene(values["scene"])
        rig = load_rig_config(values["rig_config"] or None)
        self.camera = common.camera_from(values)

        coils = SimulatedCoilBackend(
            scene=self.scene,
            calibration=rig.calibration,
            current_limit_a=rig.current_limit_a,
            overcurrent_margin_a=rig.overcurrent_margin_a,
        )
        self.k_true = np.array(coils.k_true, dtype=np.float64)
        coils.close()
        self.plant = RobotPlant(robot, scene=self.scene)
        self._camera_effects = self.scene.effects_in("camera")
        self._camera_rng = self.scene.rng(CAMERA_RNG_STREAM)
        self._info = camera_info(
            self.camera, distortion=distortion_coefficients(self._camera_effects)
        )
        self._field = np.zeros(3)
        self._currents_seen = 0
        self._closed = False
        self._t0_ns = self.get_clock().now().nanoseconds

        self.add_post_set_parameters_callback(self._on_parameters_set)

        self._pub_posture = self.create_publisher(
            Posture, topics.TRUE_POSTURE, common.publisher_qos(topics.TRUE_POSTURE)
        )
        self._pub_image = self.create_publisher(
            Image, topics.CAMERA_IMAGE, common.publisher_qos(topics.CAMERA_IMAGE)
        )
        self._pub_info = self.create_publisher(
            CameraInfo, topics.CAMERA_INFO, common.publisher_qos(topics.CAMERA_INFO)
        )
        self.create_subscription(
            CoilCurrents,
            topics.COIL_CURRENTS,
            self._on_currents,
            common.subscription_qos(topics.COIL_CURRENTS),
        )
        self._plant_timer = self.create_timer(1.0 / plant_rate, self._on_plant)
        self._camera_timer = self.create_timer(1.0 / fps, self._on_camera)
        self.get_logger().info(
            f"simulated rig: robot {robot.name!r} ({self.plant.rod.n} segments), "
            f"scene {self.scene.name!r} "
            f"(robot effects: {', '.join(self.plant.parts) or 'none'}; camera effects: "
            f"{', '.join(self._camera_effects) or 'none'}), {fps:g} fps, plant {plant_rate:g} Hz"
        )

    @property
    def state(self) -> PlantState:
        """The latest plant state."""
        return self.plant.state

    # -- callbacks --------------------------------------------------------------------
    def _on_currents(self, msg: CoilCurrents) -> None:
        if self._closed:
            return
        currents = np.asarray(msg.measured_a, dtype=np.float64)
        if currents.shape != (3,) or not np.all(np.isfinite(currents)):
            self.get_logger().warning(
                f"ignoring coil currents {currents.tolist()}: not 3 finite numbers",
                throttle_duration_sec=1.0,
            )
            return
        self._field = self.k_true @ currents
        self._currents_seen += 1

    def _on_plant(self) -> None:
        if self._closed:
            return
        now = self.get_clock().now()
        try:
            state = self.plant.update(self._field, (now.nanoseconds - self._t0_ns) * 1e-9)
        except Exception as err:  # noqa: BLE001 - keep the last posture, keep the rig running
            self.get_logger().error(
                f"plant update failed for the field {self._field.tolist()} A/m: "
                f"{type(err).__name__}: {err}",
                throttle_duration_sec=1.0,
            )
            return
        common.publish(
            self,
            self._pub_posture,
            convert.posture(
                state.theta,
                state.shape_xy_m,
                stamp=now.to_msg(),
                branch=state.branch,
                stable=state.stable,
                margin=state.margin,
                magnitude_a_per_m=state.magnitude,
                direction_rad=state.phi,
                snapped=state.snapped,
            ),
        )

    def _on_camera(self) -> None:
        if self._closed:
            return
        now = self.get_clock().now()
        # what a camera sees of the rod: the corner-free centreline (tip tangent theta_n),
        # not the polyline of n straight segments that /rig/true_posture carries
        shape = self.plant.rod.smooth_shape(self.plant.state.theta)
        try:
            ideal = render_robot(shape, self.camera)
            frame = apply_camera_effects(
                ideal,
                self._camera_effects,
                self._camera_rng,
                (now.nanoseconds - self._t0_ns) * 1e-9,
                camera=self.camera,
            )
        except Exception as err:  # noqa: BLE001 - a failed frame must not stop the simulated rig
            self.get_logger().error(
                f"camera frame failed: {type(err).__name__}: {err}", throttle_duration_sec=1.0
            )
            return
        if frame is None:  # dropped
            return
        stamp = now.to_msg()
        common.publish(self, self._pub_image, convert.image_mono8(frame, stamp, CAMERA_FRAME))
        common.publish(self, self._pub_info, convert.camera_info(self._info, stamp, CAMERA_FRAME))

    def _on_parameters_set(self, params: Sequence[Any]) -> None:
        for p in params:
            if p.name == "fps":
                self._camera_timer.timer_period_ns = int(round(1e9 / float(p.value)))
            elif p.name == "plant_rate_hz":
                self._plant_timer.timer_period_ns = int(round(1e9 / float(p.value)))

    def close(self) -> None:
        """Stop simulating and publishing (the callbacks return at once). Safe to call twice."""
        self._closed = True


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros rig_sim``."""
    return common.run_node(RigSimNode, args)


__all__ = ["RigSimNode", "SPECS", "main"]

if __name__ == "__main__":
    raise SystemExit(main())
