"""Node ``rig_sim``: the simulated rig: coil currents -> field -> robot -> camera frames.

A thin adapter around :class:`amscr_ros.rig.plant.RobotPlant` and the camera renderer
(:func:`amscr_ros.rig.camera_scene.render_frame`: :func:`amscr_ros.rig.camera.render_robot`
plus the scene's camera effects, or, with the lab's render-stage effects (camera_pose,
rod, background, lighting; e.g. the scene ``lab_camera``), the jig drawn through them).

Data path
---------
- subscribes ``coils/currents`` (amscr_msgs/CoilCurrents, reliable) and keeps the
  latest ``measured_a`` (:class:`amscr_ros.rig.DriverLink`). The field at the robot is
  ``K_true @ I_measured``: ``K_true`` is the scene's true calibration
  (``calibration_mismatch``; the model K of rig.yaml when the scene has none). With the
  scene's ``current_noise`` the sensor noise therefore reaches the simulated field too
  (the amplifiers' true currents live in coil_driver's backend, which this node does not
  see). Currents that no driver could have measured (not 3 finite numbers, or beyond
  the rig's limit + trip margin) are refused and counted; the field stays as it was.
- the supplies' watchdog: no currents for ``driver_timeout_s`` (a driver killed or
  hung) is the driver gone, and the field is zero, as real programmable supplies switch
  their outputs off when their driver stops talking (logged once; the field returns
  with fresh currents).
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

Simulated time
--------------
With ``publish_clock`` the node runs its own simulated time: it publishes ``/clock``
(rosgraph_msgs/Clock, ``clock_rate_hz`` messages per wall second, reliable depth 1: any
``use_sim_time`` node follows it) running ``time_scale`` times faster than the wall
clock (from the wall time at start), runs its plant and camera at their rates in that
time, and stamps everything with it. Nodes started with ``use_sim_time:=true`` then
follow it (their timers step with the ``/clock`` messages). ``time_scale`` other than 1
needs ``publish_clock``.

Diagnostics (``rig_sim: simulated rig``, once a second): plant updates, camera frames and
``/clock`` messages against their rates, refused currents, the driver's presence.

Parameters
----------
Read-only: robot ("conventional": a name in config/robots or a YAML path), scene
("ideal"), rig_config ("" = config/rig.yaml), driver_timeout_s (0.5), publish_clock
(false), time_scale (1), clock_rate_hz (250), and the camera: width_px, height_px,
px_per_mm, base_u_px, base_v_px, focal_px, robot_width_mm (default: the robot's in-plane
thickness), clamp_length_mm, clamp_block_width_mm, clamp_block_length_mm,
background_grey, robot_grey, clamp_grey (see :class:`amscr_ros.rig.camera.CameraSpec`;
the tracker's geometry parameters must match). At run time: fps, plant_rate_hz.
Declared from :data:`SPECS` (ranges there; see docs/parameters.md).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from amscr_msgs.msg import CoilCurrents, Posture
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image

from amscr_ros.bags import topics
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParameterError, ParamSpec, config_check, replace_spec
from amscr_ros.rig import (
    DriverLink,
    PlantState,
    RobotPlant,
    SimulatedCoilBackend,
    camera_info,
    distortion_coefficients,
    load_rig_config,
    load_robot,
    load_scene,
    render_frame,
)

NODE_NAME = "rig_sim"
CAMERA_FRAME = "camera"
CAMERA_RNG_STREAM = "camera"
"""The scene's random stream of the camera effects (noise, drops)."""
CLOCK_TOPIC = "/clock"
"""Where ``use_sim_time`` nodes look for the time (global: not moved by a namespace)."""

ROBOT = ParamSpec(
    "robot",
    "conventional",
    "robot: a name in config/robots or a YAML path",
    nonempty=True,
    check=config_check("robots", "robot"),
)
SPECS: tuple[ParamSpec, ...] = (
    ROBOT,
    ParamSpec(
        "scene",
        "ideal",
        "scene of the simulated rig (name or YAML path)",
        nonempty=True,
        check=config_check("scenes", "scene"),
    ),
    ParamSpec(
        "rig_config",
        "",
        "rig calibration (YAML) for the model K; empty: the package's config/rig.yaml",
        check=config_check("", "rig config"),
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
    ParamSpec(
        "driver_timeout_s",
        0.5,
        "the supplies' watchdog: no coils/currents for this long is the driver gone, the field 0",
        unit="s",
        low=0.01,
        high=10.0,
    ),
    ParamSpec(
        "publish_clock",
        False,
        "publish /clock: run and stamp on the simulated rig's own time",
    ),
    ParamSpec(
        "time_scale",
        1.0,
        "simulated seconds per wall second (with publish_clock; > 1: faster than real time)",
        low=0.01,
        high=100.0,
    ),
    ParamSpec(
        "clock_rate_hz",
        250.0,
        "/clock messages per wall second (with publish_clock)",
        unit="Hz",
        low=1.0,
        high=2000.0,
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
        self.publish_clock = bool(values["publish_clock"])
        self.time_scale = float(values["time_scale"])
        if self.time_scale != 1.0 and not self.publish_clock:
            raise ParameterError(
                f"parameter time_scale={self.time_scale:g} needs publish_clock:=true (the "
                "simulated rig can only run faster than real time on its own /clock)"
            )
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
        self.link = DriverLink(
            self.k_true,
            current_limit_a=rig.current_limit_a,
            overcurrent_margin_a=rig.overcurrent_margin_a,
            timeout_s=values["driver_timeout_s"],
        )
        self._driver_gone_said = False
        self.plant = RobotPlant(robot, scene=self.scene)
        self._camera_effects = self.scene.effects_in("camera")
        self._camera_rng = self.scene.rng(CAMERA_RNG_STREAM)
        self._info = camera_info(
            self.camera, distortion=distortion_coefficients(self._camera_effects)
        )
        self._closed = False
        # the time base: the node clock, or the simulated rig's own time (publish_clock)
        self._wall0_ns = time.monotonic_ns()
        self._epoch_ns = time.time_ns()
        self._t0_ns = self._now_ns()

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
        self._steady = Clock(clock_type=ClockType.STEADY_TIME) if self.publish_clock else None
        self._plant_timer = self._timer(plant_rate, self._on_plant)
        self._camera_timer = self._timer(fps, self._on_camera)
        self._pub_clock = None
        if self.publish_clock:
            self._pub_clock = self.create_publisher(ClockMsg, CLOCK_TOPIC, QoSProfile(depth=1))
            self.create_timer(1.0 / values["clock_rate_hz"], self._on_clock, clock=self._steady)

        self.diagnostics = common.Diagnostics(self, name="simulated rig")
        self._plant_rate = self.diagnostics.rate("plant updates", plant_rate)
        self._frame_rate = self.diagnostics.rate("camera frames", fps)
        self._clock_rate = (
            self.diagnostics.rate(CLOCK_TOPIC, values["clock_rate_hz"])
            if self.publish_clock
            else None
        )
        self.diagnostics.value("driver", self._driver_presence)
        self.diagnostics.value(
            "time_scale", lambda: self.time_scale if self.publish_clock else 1.0
        )
        self.diagnostics.check(self._judge)
        self.get_logger().info(
            f"simulated rig: robot {robot.name!r} ({self.plant.rod.n} segments), "
            f"scene {self.scene.name!r} "
            f"(robot effects: {', '.join(self.plant.parts) or 'none'}; camera effects: "
            f"{', '.join(self._camera_effects) or 'none'}), {fps:g} fps, plant {plant_rate:g} Hz"
            + (
                f"; publishing /clock at {self.time_scale:g} x real time"
                if self.publish_clock
                else ""
            )
        )

    # -- time -------------------------------------------------------------------------
    def _now_ns(self) -> int:
        """Now on the rig's time base, ns: the simulated time, or the node clock."""
        if self.publish_clock:
            elapsed = time.monotonic_ns() - self._wall0_ns
            return self._epoch_ns + int(round(self.time_scale * elapsed))
        return int(self.get_clock().now().nanoseconds)

    def _t(self, now_ns: int) -> float:
        return (now_ns - self._t0_ns) * 1e-9

    def _timer(self, rate_hz: float, callback: Callable[[], None]) -> Any:
        """A timer at ``rate_hz`` on the rig's time base (scaled wall time, or the node clock)."""
        if self._steady is not None:
            return self.create_timer(
                1.0 / (rate_hz * self.time_scale), callback, clock=self._steady
            )
        return self.create_timer(1.0 / rate_hz, callback)

    def _on_clock(self) -> None:
        if self._closed or self._pub_clock is None:
            return
        msg = ClockMsg()
        msg.clock = convert.stamp_from_ns(self._now_ns())
        if common.publish(self, self._pub_clock, msg) and self._clock_rate is not None:
            self._clock_rate.tick()

    @property
    def state(self) -> PlantState:
        """The latest plant state."""
        return self.plant.state

    # -- callbacks --------------------------------------------------------------------
    def _on_currents(self, msg: CoilCurrents) -> None:
        if self._closed:
            return
        why = self.link.receive(list(msg.measured_a), self._t(self._now_ns()))
        if why is not None:
            self.diagnostics.dropped("coil currents (refused)")
            self.get_logger().warning(f"ignoring {why}", throttle_duration_sec=1.0)

    def _driver_presence(self) -> str:
        link = self.link.state(self._t(self._now_ns()))
        return "present" if link.present else ("gone" if link.gone else "never seen")

    def _judge(self) -> tuple[int, str] | None:
        link = self.link.state(self._t(self._now_ns()))
        if link.gone:
            return common.Diagnostics.WARN, (
                f"no coil currents for {link.age_s:.2f} s: driver gone, field 0 "
                "(the supplies' watchdog)"
            )
        return None

    def _on_plant(self) -> None:
        if self._closed:
            return
        now_ns = self._now_ns()
        t = self._t(now_ns)
        link = self.link.state(t)
        if link.gone and not self._driver_gone_said:
            self._driver_gone_said = True
            self.get_logger().warning(
                f"no coil currents for {link.age_s:.2f} s (driver_timeout_s "
                f"{self.link.timeout_s:g} s): the driver is gone, and the supplies' watchdog "
                "switched the outputs off: field 0"
            )
        elif link.present:
            self._driver_gone_said = False
        try:
            state = self.plant.update(link.field_a_per_m, t)
        except Exception as err:  # noqa: BLE001 - keep the last posture, keep the rig running
            self.get_logger().error(
                f"plant update failed for the field {link.field_a_per_m.tolist()} A/m: "
                f"{type(err).__name__}: {err}",
                throttle_duration_sec=1.0,
            )
            return
        self._plant_rate.tick()
        common.publish(
            self,
            self._pub_posture,
            convert.posture(
                state.theta,
                state.shape_xy_m,
                stamp=convert.stamp_from_ns(now_ns),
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
        now_ns = self._now_ns()
        # what a camera sees of the rod: the corner-free centreline (tip tangent theta_n),
        # not the polyline of n straight segments that /rig/true_posture carries
        shape = self.plant.rod.smooth_shape(self.plant.state.theta)
        try:
            frame = render_frame(
                shape, self.camera, self._camera_effects, self._camera_rng, self._t(now_ns)
            )
        except Exception as err:  # noqa: BLE001 - a failed frame must not stop the simulated rig
            self.get_logger().error(
                f"camera frame failed: {type(err).__name__}: {err}", throttle_duration_sec=1.0
            )
            return
        if frame is None:  # dropped
            return
        stamp = convert.stamp_from_ns(now_ns)
        if common.publish(self, self._pub_image, convert.image_mono8(frame, stamp, CAMERA_FRAME)):
            self._frame_rate.tick()
        common.publish(self, self._pub_info, convert.camera_info(self._info, stamp, CAMERA_FRAME))

    def _on_parameters_set(self, changed: Sequence[Any]) -> None:
        scale = self.time_scale if self.publish_clock else 1.0
        for p in changed:
            if p.name == "fps":
                self._camera_timer.timer_period_ns = int(round(1e9 / (float(p.value) * scale)))
                self._frame_rate.configured_hz = float(p.value)
            elif p.name == "plant_rate_hz":
                self._plant_timer.timer_period_ns = int(round(1e9 / (float(p.value) * scale)))
                self._plant_rate.configured_hz = float(p.value)

    def close(self) -> None:
        """Stop simulating and publishing (the callbacks return at once). Safe to call twice."""
        self._closed = True


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros rig_sim``."""
    return common.run_node(RigSimNode, args)


__all__ = ["RigSimNode", "SPECS", "main"]

if __name__ == "__main__":
    raise SystemExit(main())
