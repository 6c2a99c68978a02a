"""Node ``coil_driver``: field requests -> coil currents, with states, watchdog and limits.

A thin adapter around :class:`amscr_ros.rig.driver.CoilDriver` (all the logic: states,
vector limit, ramp, watchdog, faults) and a hardware backend from
:func:`amscr_ros.rig.backends.make_backend` (the shipped one is simulated).

Topics
------
- subscribes ``field/request`` (amscr_msgs/FieldRequest, reliable). A request with a
  non-finite, negative or above ``max_field_a_per_m`` (rig.yaml) magnitude, or a
  non-finite direction, is rejected with a warning and never reaches the coils. A request
  that needs more than ``current_limit_a`` on some coil is scaled down as a whole vector
  (direction kept) and flagged ``saturated`` with its ``saturation_scale``.
- publishes ``coils/currents`` (amscr_msgs/CoilCurrents) and ``field/applied``
  (amscr_msgs/FieldState: the field of the *measured* currents through the model K, its
  direction unwrapped near the last accepted request) at every step, ``rate_hz``.
- publishes ``diagnostics`` (diagnostic_msgs/DiagnosticArray) at 1 Hz: state,
  saturation, watchdog, temperature, power, fault, rejected requests. Level OK; WARN when
  the last request was saturated or the watchdog tripped; ERROR on a fault or a latched
  emergency stop.

Services (std_srvs/Trigger; ``success`` and ``message`` from the driver's Transition)
-------------------------------------------------------------------------------------
``~/enable``, ``~/disable``, ``~/emergency_stop`` (latched: 0 A at once, refused enable
until ``~/reset``), ``~/reset`` (back to disabled, last request cleared).

Parameters
----------
Declared from :data:`SPECS` (ranges there; see docs/parameters.md). rate_hz (200),
ramp_tau_s and command_timeout_s (defaults from rig.yaml; ``.inf`` turns the watchdog
off) can be changed at run time; current_limit_a (from rig.yaml; an override may only
lower it), backend ("simulated"), scene ("ideal"), rig_config ("" = the package's
config/rig.yaml) are read-only. auto_enable (true) enables the driver at start:
convenient on the simulated rig; set it false on real hardware so that someone has to
call ``~/enable``.

Time: the driver runs on the node clock, in seconds since the node started (monotonic
even if the clock jumps back, e.g. a restarted sim time). On shutdown (:meth:`close`,
called by :func:`amscr_ros.nodes.common.run_node`) the coils are driven to 0 A.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Sequence
from typing import Any

import numpy as np
from amscr_msgs.msg import CoilCurrents, FieldRequest, FieldState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_srvs.srv import Trigger

from amscr_ros.bags import topics
from amscr_ros.errors import AmscrError
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParamSpec, replace_spec
from amscr_ros.rig import (
    CoilDriver,
    DriverMode,
    DriverState,
    RigConfig,
    Transition,
    field_magnitude_direction,
    load_rig_config,
    load_scene,
    make_backend,
)

NODE_NAME = "coil_driver"

RIG_CONFIG = ParamSpec(
    "rig_config",
    "",
    "rig calibration and limits (YAML); empty: the package's config/rig.yaml",
)
_RIG = RigConfig()
SPECS: tuple[ParamSpec, ...] = (
    RIG_CONFIG,
    ParamSpec(
        "current_limit_a",
        _RIG.current_limit_a,
        "per-coil current limit (default and upper bound: rig.yaml's; an override may only "
        "lower it)",
        unit="A",
        low=0.0,
        low_open=True,
        high=_RIG.current_limit_a,
    ),
    ParamSpec("backend", "simulated", "coil hardware backend", nonempty=True),
    ParamSpec("scene", "ideal", "scene of the simulated rig (name or YAML path)", nonempty=True),
    ParamSpec(
        "auto_enable",
        True,
        "enable the driver at start (simulated rig; false on real hardware)",
    ),
    ParamSpec(
        "rate_hz",
        200.0,
        "driver step and publish rate",
        unit="Hz",
        low=1.0,
        high=2000.0,
        read_only=False,
    ),
    ParamSpec(
        "ramp_tau_s",
        _RIG.ramp_tau_s,
        "first-order ramp of the commanded currents (0 = immediate; default: rig.yaml's)",
        unit="s",
        low=0.0,
        high=60.0,
        read_only=False,
    ),
    ParamSpec(
        "command_timeout_s",
        _RIG.command_timeout_s,
        "watchdog: no request for this long ramps to 0 A (inf: no watchdog; default: rig.yaml's)",
        unit="s",
        low=0.0,
        low_open=True,
        allow_inf=True,
        read_only=False,
    ),
)
"""The node's parameters; defaults of the rig's values as the shipped rig.yaml gives them
(:func:`specs_for_rig` puts in those of the rig file actually used)."""


def specs_for_rig(rig: RigConfig) -> tuple[ParamSpec, ...]:
    """:data:`SPECS` with the defaults (and the current limit's bound) of ``rig``."""
    specs = replace_spec(
        SPECS, "current_limit_a", default=rig.current_limit_a, high=rig.current_limit_a
    )
    specs = replace_spec(specs, "ramp_tau_s", default=rig.ramp_tau_s)
    return replace_spec(specs, "command_timeout_s", default=rig.command_timeout_s)


STATE_CODES = {
    DriverMode.DISABLED: CoilCurrents.STATE_DISABLED,
    DriverMode.ENABLED: CoilCurrents.STATE_ENABLED,
    DriverMode.ESTOP: CoilCurrents.STATE_ESTOP,
}
"""Driver state -> CoilCurrents.state."""

DIAGNOSTICS_PERIOD_S = 1.0


class CoilDriverNode(Node):
    """The ``coil_driver`` node (see the module docstring).

    Parameters
    ----------
    node_name : str
        Node name (default ``coil_driver``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``, ``context``).
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        rig_path = params.initial_value(self, RIG_CONFIG)
        rig = load_rig_config(rig_path or None)
        values = params.declare_parameters(self, specs_for_rig(rig))
        backend_name, scene_name = values["backend"], values["scene"]
        rate, limit, auto_enable = (
            values["rate_hz"],
            values["current_limit_a"],
            values["auto_enable"],
        )
        config = dataclasses.replace(
            rig,
            current_limit_a=limit,
            ramp_tau_s=values["ramp_tau_s"],
            command_timeout_s=values["command_timeout_s"],
        )

        backend = make_backend(
            backend_name,
            scene=load_scene(scene_name),
            calibration=config.calibration,
            current_limit_a=config.current_limit_a,
            overcurrent_margin_a=config.overcurrent_margin_a,
        )
        self.driver = CoilDriver(backend, config=config)
        self._rate_hz = rate
        self._closed = False
        self._lock = threading.Lock()  # close() may come from another thread than the executor's
        self._direction_ref = 0.0  # last accepted request's direction, rad
        self._rejected = 0
        self._last_state: DriverState | None = None
        self._t0_ns = self.get_clock().now().nanoseconds
        self._t_last = 0.0

        self.add_post_set_parameters_callback(self._on_parameters_set)

        self._pub_currents = self.create_publisher(
            CoilCurrents, topics.COIL_CURRENTS, common.publisher_qos(topics.COIL_CURRENTS)
        )
        self._pub_field = self.create_publisher(
            FieldState, topics.FIELD_APPLIED, common.publisher_qos(topics.FIELD_APPLIED)
        )
        self._pub_diag = self.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, common.publisher_qos(topics.DIAGNOSTICS)
        )
        self.create_subscription(
            FieldRequest,
            topics.FIELD_REQUEST,
            self._on_request,
            common.subscription_qos(topics.FIELD_REQUEST),
        )
        self._driver_services = [
            self.create_service(Trigger, f"~/{name}", self._trigger(action))
            for name, action in (
                ("enable", self.driver.enable),
                ("disable", self.driver.disable),
                ("emergency_stop", lambda: self.driver.emergency_stop()),
                ("reset", self.driver.reset),
            )
        ]
        self._step_timer = self.create_timer(1.0 / rate, self._on_step)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics)

        self.driver.step(self._now())
        if auto_enable:
            self.driver.enable()
        self.get_logger().info(
            f"coil driver on backend {backend_name!r} (scene {scene_name!r}), {rate:g} Hz, "
            f"limit {limit:g} A, "
            f"{'enabled' if auto_enable else 'disabled (call ~/enable)'}"
        )

    # -- time -------------------------------------------------------------------------
    def _now(self) -> float:
        """Seconds since the node started on the node clock, never going back."""
        t = (self.get_clock().now().nanoseconds - self._t0_ns) * 1e-9
        self._t_last = max(self._t_last, t)
        return self._t_last

    # -- callbacks --------------------------------------------------------------------
    def _on_request(self, msg: FieldRequest) -> None:
        with self._lock:
            if not self._closed:
                self._handle_request(msg)

    def _handle_request(self, msg: FieldRequest) -> None:
        mag, phi = float(msg.magnitude_a_per_m), float(msg.direction_rad)
        max_field = self.driver.config.max_field_a_per_m
        why = None
        if not math.isfinite(mag):
            why = f"magnitude {mag!r} A/m is not finite"
        elif not math.isfinite(phi):
            why = f"direction {phi!r} rad is not finite"
        elif mag < 0.0:
            why = f"magnitude {mag:g} A/m is negative"
        elif mag > max_field:
            why = f"magnitude {mag:g} A/m is above max_field_a_per_m={max_field:g} A/m"
        if why is None:
            try:
                limited = self.driver.request_field(mag, phi, self._now())
            except AmscrError as err:  # the driver's own validation: same outcome
                why = str(err)
            else:
                self._direction_ref = phi
                if bool(limited.saturated):
                    self.get_logger().warning(
                        f"field request {mag:g} A/m at {math.degrees(phi):.1f} deg "
                        "needs more than "
                        f"{self.driver.config.current_limit_a:g} A: "
                        f"scaled by {float(limited.scale):.3f} "
                        "(direction kept)",
                        throttle_duration_sec=1.0,
                    )
                return
        self._rejected += 1
        self.get_logger().warning(f"field request rejected: {why}", throttle_duration_sec=1.0)

    def _on_step(self) -> None:
        with self._lock:
            if self._closed:
                return
            try:
                state = self.driver.step(self._now())
            except AmscrError as err:
                self.get_logger().error(f"driver step failed: {err}; emergency stop")
                self.driver.emergency_stop(f"driver step failed: {err}")
                return
            self._last_state = state
        stamp = self.get_clock().now().to_msg()
        common.publish(
            self, self._pub_currents, convert.coil_currents(state, stamp, STATE_CODES[state.state])
        )
        mag, phi = field_magnitude_direction(
            state.field_a_per_m, reference_rad=self._direction_ref
        )
        common.publish(
            self,
            self._pub_field,
            convert.field_state(state.field_a_per_m, float(mag), float(phi), stamp),
        )

    def _on_diagnostics(self) -> None:
        state = self._last_state
        if state is None or self._closed:
            return
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [
            diagnostic_status(
                state,
                name=f"{self.get_name()}: coils",
                rejected=self._rejected,
                hardware_id=self.get_parameter("backend").value,
            )
        ]
        common.publish(self, self._pub_diag, msg)

    def _trigger(self, action: Any) -> Any:
        def handle(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            with self._lock:
                if self._closed:
                    response.success, response.message = False, "coil driver is shut down"
                    return response
                result: Transition = action()
            response.success, response.message = (
                bool(result.ok),
                f"{result.message} (state: {result.state.value})",
            )
            if result.ok:
                self.get_logger().info(f"service: {response.message}")
            else:
                self.get_logger().warning(f"service refused: {response.message}")
            return response

        return handle

    def _on_parameters_set(self, params: Sequence[Any]) -> None:
        changes: dict[str, float] = {}
        for p in params:
            if p.name == "rate_hz":
                self._rate_hz = float(p.value)
                self._step_timer.timer_period_ns = int(round(1e9 / self._rate_hz))
            elif p.name in ("ramp_tau_s", "command_timeout_s"):
                changes[p.name] = float(p.value)
        if changes:
            with self._lock:
                cfg = self.driver.config
                self.driver.config = dataclasses.replace(
                    cfg,
                    ramp_tau_s=changes.get("ramp_tau_s", cfg.ramp_tau_s),
                    command_timeout_s=changes.get("command_timeout_s", cfg.command_timeout_s),
                )

    # -- shutdown ---------------------------------------------------------------------
    def close(self) -> None:
        """Drive 0 A and close the backend. Safe to call twice, and while spinning.

        The timers are not cancelled here (cancelling from another thread races with an
        executor about to call them); the callbacks return at once once closed, and
        ``destroy_node()`` removes the timers.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self.driver.shutdown()
        self.get_logger().info("coil driver shut down: 0 A")


def diagnostic_status(
    state: DriverState, *, name: str, rejected: int = 0, hardware_id: str = ""
) -> DiagnosticStatus:
    """A DiagnosticStatus of the driver: OK, WARN (saturated, watchdog), ERROR (fault, e-stop)."""
    st = DiagnosticStatus()
    st.name, st.hardware_id = name, str(hardware_id)
    if state.state is DriverMode.ESTOP or state.fault:
        st.level = DiagnosticStatus.ERROR
        st.message = f"emergency stop: {state.fault}" if state.fault else "emergency stop latched"
    elif state.saturated or state.watchdog_tripped:
        st.level = DiagnosticStatus.WARN
        parts = []
        if state.saturated:
            parts.append(f"saturated (scale {state.saturation_scale:.3f})")
        if state.watchdog_tripped:
            parts.append("watchdog tripped: no request, ramping to 0 A")
        st.message = "; ".join(parts)
    else:
        st.level = DiagnosticStatus.OK
        st.message = state.state.value

    def fmt(v: float | None, unit: str) -> str:
        return "n/a" if v is None else f"{v:.3f} {unit}"

    values = {
        "state": state.state.value,
        "saturated": str(state.saturated).lower(),
        "saturation_scale": f"{state.saturation_scale:.4f}",
        "watchdog_tripped": str(state.watchdog_tripped).lower(),
        "temperature": fmt(state.temperature_c, "degC"),
        "power": fmt(state.power_w, "W"),
        "fault": state.fault or "",
        "commanded_a": np.array2string(np.asarray(state.commanded_a), precision=4),
        "measured_a": np.array2string(np.asarray(state.measured_a), precision=4),
        "rejected_requests": str(int(rejected)),
    }
    st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return st


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros coil_driver``."""
    return common.run_node(CoilDriverNode, args)


__all__ = ["CoilDriverNode", "SPECS", "STATE_CODES", "diagnostic_status", "main", "specs_for_rig"]

if __name__ == "__main__":
    raise SystemExit(main())
