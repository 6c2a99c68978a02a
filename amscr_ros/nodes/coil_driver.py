"""Node ``coil_driver``: a managed node turning field requests into coil currents.

A thin adapter: all the logic (states, vector limit, ramps, watchdog, trips) is
:class:`amscr_ros.rig.CoilDriver`, the hardware a backend from
:func:`amscr_ros.rig.make_backend` (``simulated``, or ``scpi`` supplies). This module maps
them onto a ROS 2 lifecycle (rclpy.lifecycle; ros2/demos ``lifecycle_py`` is the model)
and onto topics and services.

Lifecycle (``coil_driver/change_state``, ``coil_driver/get_state``)
------------------------------------------------------------------
- *unconfigured* (at start): no backend, nothing flows, nothing is published.
- **configure** opens the backend (every output off, 0 A) -> *inactive*: the driver is
  disabled at 0 A and publishes its state. A backend that cannot be opened fails the
  transition (one line in the log), and the node stays unconfigured.
- **activate** enables the driver (outputs on) -> *active*: requests are driven. Refused
  while an emergency stop is latched (``coil_driver/reset`` first).
- **deactivate** -> *inactive*, **cleanup** -> *unconfigured* (the backend closed) and
  **shutdown** (from any state; the process then exits with status 0) bring the
  currents to 0 A through the safe ramp (``safe_ramp_s`` of rig.yaml, <= 0.2 s) and
  switch the outputs off first, publishing every step down to the zero state.

No current flows before activate. Only the simulated rig's bring-up and launch file
drive these transitions; on a real rig someone does, on purpose.

Topics (relative names: ``__ns`` moves the whole driver)
--------------------------------------------------------
- subscribes ``field/request`` (amscr_msgs/FieldRequest, reliable). A request with a
  non-finite, negative or above ``max_field_a_per_m`` (rig.yaml) magnitude, or a
  non-finite direction, is rejected (counted in the diagnostics) and never reaches the
  coils; one that needs more than ``current_limit_a`` on some coil is scaled down as a
  whole vector (direction kept) and flagged ``saturated``.
- publishes ``coils/currents`` (amscr_msgs/CoilCurrents: requested, commanded and
  *measured* currents as the backend reports them, never clipped; state, saturation,
  watchdog, fault) and ``field/applied`` (amscr_msgs/FieldState: the field of the
  measured currents through the model K, its direction unwrapped near the last
  accepted request) after every accepted request at once, and at ``rate_hz`` from a
  timer between requests (the ramp and the watchdog need it).
- publishes ``diagnostics`` once a second (:class:`amscr_ros.nodes.common.Diagnostics`,
  ``coil_driver: coils``): the rate of ``coils/currents`` against ``rate_hz``, rejected
  requests, and the driver's state, saturation, watchdog, temperature, power, fault,
  currents and backend; level WARN when saturated or the watchdog tripped, ERROR on a
  latched fault or e-stop.

Services (std_srvs/Trigger, relative: ``coil_driver/enable`` ...)
----------------------------------------------------------------
``~/enable`` (only while active), ``~/disable`` (the safe ramp, then outputs off),
``~/emergency_stop`` (latched: 0 A and outputs off at once), ``~/reset`` (back to
disabled, last request cleared).

Parameters
----------
Declared from :data:`SPECS` (see docs/parameters.md and docs/hardware.md). rate_hz,
ramp_tau_s and command_timeout_s can be changed at run time; the rest is read-only:
current_limit_a (an override may only lower rig.yaml's), rig_config, backend, scene
(simulated backend), and the scpi backend's visa_library, visa_resources,
visa_timeout_s, supply_dialect, supply_compliance_v, supply_watchdog_s,
supply_poll_period_s, supply_update_period_s. With the scpi backend's watchdog armed, a
rate_hz whose period times 2 exceeds supply_watchdog_s is refused at configure and at run
time (the steps are what feeds the supplies' watchdog).

Stopping: SIGINT and SIGTERM are recorded by the shared stop handler
(:data:`amscr_ros.nodes.entry.STOP`; rclpy's handlers, which would shut the context down
first, are not installed) and end the spin at the next poll, never inside a callback or
inside rclpy; :meth:`CoilDriverNode.close` then ramps to 0 A, publishes the zero state
and closes the backend before the context goes. A SIGKILL cannot be caught: the
supplies' own watchdog switches them off (armed by the scpi backend; modelled by rig_sim
for the simulated rig).

Time: the node clock (sim time with ``use_sim_time``), in seconds since the node started,
never going back.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from amscr_msgs.msg import CoilCurrents, FieldRequest, FieldState
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_srvs.srv import Trigger

from amscr_ros.bags import topics
from amscr_ros.errors import AmscrError
from amscr_ros.nodes import common, convert, params
from amscr_ros.params import ParameterError, ParamSpec, config_check, replace_spec
from amscr_ros.rig import (
    BACKENDS,
    CoilDriver,
    DriverMode,
    DriverState,
    RigConfig,
    Transition,
    load_rig_config,
    make_backend,
)
from amscr_ros.rig.backends.scpi import (
    DEFAULT_RESOURCES,
    DIALECTS,
    ScpiSettings,
    step_rate_problem,
)
from amscr_ros.rig.coils import smallest_current_limit_a

NODE_NAME = "coil_driver"

RIG_CONFIG = ParamSpec(
    "rig_config",
    "",
    "rig calibration and limits (YAML); empty: the package's config/rig.yaml",
    check=config_check("", "rig config"),
)
_RIG = RigConfig()
_SCPI = ScpiSettings()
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
    ParamSpec("backend", "simulated", "coil hardware backend", choices=tuple(sorted(BACKENDS))),
    ParamSpec(
        "scene",
        "ideal",
        "simulated backend: scene of the simulated rig (name or YAML path)",
        nonempty=True,
        check=config_check("scenes", "scene"),
    ),
    ParamSpec(
        "visa_library",
        _SCPI.visa_library,
        "scpi backend: PyVISA library (@py, @ivi, FILE@sim; empty: the shipped simulated "
        "supplies config/instruments/bench_supply.yaml)",
    ),
    ParamSpec(
        "visa_resources",
        list(DEFAULT_RESOURCES),
        "scpi backend: VISA resource names, one three-channel supply or three (x, y, z)",
        nonempty=True,
    ),
    ParamSpec(
        "visa_timeout_s",
        _SCPI.visa_timeout_s,
        "scpi backend: time-out of every read",
        unit="s",
        low=0.01,
        high=10.0,
    ),
    ParamSpec(
        "supply_dialect",
        _SCPI.supply_dialect,
        "scpi backend: SCPI dialect of the supplies",
        choices=tuple(sorted(DIALECTS)),
    ),
    ParamSpec(
        "supply_compliance_v",
        _SCPI.supply_compliance_v,
        "scpi backend: voltage compliance of every output, read back (0: R x I_max, "
        "rig.yaml's coil_resistance_ohm x current_limit_a; else at least 0.1 V)",
        unit="V",
        low=0.0,
        high=1000.0,
    ),
    ParamSpec(
        "supply_watchdog_s",
        _SCPI.supply_watchdog_s,
        "scpi backend: the supplies' output watchdog (outputs off after this long without "
        "SCPI traffic; 0 = not armed)",
        unit="s",
        low=0.0,
        high=60.0,
    ),
    ParamSpec(
        "supply_poll_period_s",
        _SCPI.supply_poll_period_s,
        "scpi backend: read-back of the currents and the error queues",
        unit="s",
        low=1e-3,
        high=1.0,
    ),
    ParamSpec(
        "supply_update_period_s",
        _SCPI.supply_update_period_s,
        "scpi backend: shortest time between setpoint writes (0 A goes at once)",
        unit="s",
        low=0.0,
        high=1.0,
    ),
    ParamSpec(
        "rate_hz",
        200.0,
        "driver step and publish rate between requests",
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
        "watchdog: no request for this long takes the safe ramp to 0 A (inf: no watchdog; "
        "default: rig.yaml's)",
        unit="s",
        low=0.0,
        low_open=True,
        allow_inf=True,
        read_only=False,
    ),
)
"""The node's parameters; defaults of the rig's values as the shipped rig.yaml gives them
(:func:`specs_for_rig` puts in those of the rig file actually used)."""

BACKEND_PARAMETERS: dict[str, tuple[str, ...]] = {
    name: tuple(getattr(cls, "OPTIONS", ())) for name, cls in BACKENDS.items()
}
"""The parameters passed to each backend's ``from_config`` (its ``OPTIONS``, same names)."""


def specs_for_rig(rig: RigConfig) -> tuple[ParamSpec, ...]:
    """:data:`SPECS` with the defaults (and the current limit's bound) of ``rig``."""
    specs = replace_spec(
        SPECS, "current_limit_a", default=rig.current_limit_a, high=rig.current_limit_a
    )
    specs = replace_spec(specs, "ramp_tau_s", default=rig.ramp_tau_s)
    return replace_spec(specs, "command_timeout_s", default=rig.command_timeout_s)


def check_current_limit(limit_a: float, rig: RigConfig) -> None:
    """Refuse a ``current_limit_a`` override below what ``rig`` needs, naming the parameter.

    Raises
    ------
    ParameterError
        The smallest value accepted and why (the working field's current, or the
        over-current margin's 10 %).
    """
    smallest, why = smallest_current_limit_a(rig)
    if limit_a * (1.0 + 1e-12) < smallest:
        raise ParameterError(
            f"parameter current_limit_a={limit_a:g} A is below the smallest this rig accepts, "
            f"{smallest:.4g} A: {why}"
        )


STATE_CODES = {
    DriverMode.DISABLED: CoilCurrents.STATE_DISABLED,
    DriverMode.ENABLED: CoilCurrents.STATE_ENABLED,
    DriverMode.ESTOP: CoilCurrents.STATE_ESTOP,
}
"""Driver state -> CoilCurrents.state."""

SAFE_STOP_PERIOD_S = 0.005
"""Step period of the ramps to 0 A in deactivate, cleanup, shutdown and close, s."""

ACK_TIMEOUT_S = 1.0
"""How long a clean stop waits for the subscribers to acknowledge the zero state, s."""

EXIT_DELAY_S = 0.1
"""After a lifecycle shutdown, the process ends this long later (the answer goes out first)."""


class CoilDriverNode(LifecycleNode):
    """The ``coil_driver`` managed node (see the module docstring).

    Parameters
    ----------
    node_name : str
        Node name (default ``coil_driver``).
    **kwargs
        Passed to :class:`rclpy.lifecycle.LifecycleNode` (``parameter_overrides``,
        ``context``, ...).
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        rig_path = params.initial_value(self, RIG_CONFIG)
        rig = load_rig_config(rig_path or None)
        values = params.declare_parameters(self, specs_for_rig(rig))
        check_current_limit(values["current_limit_a"], rig)
        self.config = dataclasses.replace(
            rig,
            current_limit_a=values["current_limit_a"],
            ramp_tau_s=values["ramp_tau_s"],
            command_timeout_s=values["command_timeout_s"],
        )
        self.backend_name: str = values["backend"]
        self._backend_options = {k: values[k] for k in BACKEND_PARAMETERS[self.backend_name]}
        self.driver: CoilDriver | None = None
        self._rate_hz = float(values["rate_hz"])
        self._period_s = 1.0 / self._rate_hz
        self._closed = False
        self._lock = threading.RLock()  # close() may come from another thread than spin's
        self._direction_ref = 0.0  # last accepted request's direction, rad
        self._last_state: DriverState | None = None
        self._last_step_t: float | None = None
        self._t0_ns = self.get_clock().now().nanoseconds
        self._t_last = 0.0
        self._exit_timer: Any = None
        self.exit_on_shutdown = False
        """After a lifecycle shutdown, shut the context down too (``main`` sets it: the
        process then exits with status 0; in a shared context nothing else stops)."""

        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._pub_currents = self.create_publisher(
            CoilCurrents, topics.COIL_CURRENTS, common.publisher_qos(topics.COIL_CURRENTS)
        )
        self._pub_field = self.create_publisher(
            FieldState, topics.FIELD_APPLIED, common.publisher_qos(topics.FIELD_APPLIED)
        )
        self.create_subscription(
            FieldRequest,
            topics.FIELD_REQUEST,
            self._on_request,
            common.subscription_qos(topics.FIELD_REQUEST),
        )
        for name, action in (
            ("enable", self._enable),
            ("disable", lambda d: d.disable()),
            ("emergency_stop", lambda d: d.emergency_stop()),
            ("reset", lambda d: d.reset()),
        ):
            self.create_service(Trigger, f"~/{name}", self._trigger(name, action))
        self._step_timer = self.create_timer(self._period_s, self._on_step)

        self.diagnostics = common.Diagnostics(self, name="coils", hardware_id=self.backend_name)
        # judged only while active: an unconfigured driver publishes nothing on purpose
        self._published = self.diagnostics.rate(
            topics.COIL_CURRENTS.lstrip("/"),
            self._rate_hz,
            expected=lambda: self._lifecycle_label() == "active",
        )
        for key, get in (
            ("lifecycle", self._lifecycle_label),
            ("state", lambda: self._state_value(lambda s: s.state.value, "unconfigured")),
            ("saturated", lambda: self._state_value(lambda s: s.saturated, False)),
            ("saturation_scale", lambda: self._state_value(lambda s: s.saturation_scale, 1.0)),
            ("watchdog_tripped", lambda: self._state_value(lambda s: s.watchdog_tripped, False)),
            ("output_on", lambda: self._state_value(lambda s: s.output_on, False)),
            ("temperature", lambda: self._state_value(lambda s: _unit(s.temperature_c, "degC"))),
            ("power", lambda: self._state_value(lambda s: _unit(s.power_w, "W"))),
            ("fault", lambda: self._state_value(lambda s: s.fault or "", "")),
            ("commanded_a", lambda: self._state_value(lambda s: _amps(s.commanded_a))),
            ("measured_a", lambda: self._state_value(lambda s: _amps(s.measured_a))),
        ):
            self.diagnostics.value(key, get)
        self.diagnostics.check(self._judge)
        self.get_logger().info(
            f"coil driver ({self.backend_name} backend, limit {self.config.current_limit_a:g} A"
            f", {self._rate_hz:g} Hz): unconfigured, 0 A; configure, then activate "
            f"({self.get_name()}/change_state)"
        )

    # -- time ---------------------------------------------------------------------------
    def _now(self) -> float:
        """Seconds since the node started on the node clock, never going back."""
        t = (self.get_clock().now().nanoseconds - self._t0_ns) * 1e-9
        self._t_last = max(self._t_last, t)
        return self._t_last

    # -- lifecycle ----------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the backend (outputs off, 0 A): inactive, disabled."""
        with self._lock:
            if self._closed:
                return TransitionCallbackReturn.FAILURE
            why = self._step_rate_problem(self._rate_hz)
            if why is not None:
                self.get_logger().error(f"configure failed: {why}")
                return TransitionCallbackReturn.FAILURE
            try:
                backend = make_backend(
                    self.backend_name, config=self.config, **self._backend_options
                )
            except AmscrError as err:
                self.get_logger().error(f"configure failed: {err}")
                return TransitionCallbackReturn.FAILURE
            self.driver = CoilDriver(backend, config=self.config)
            self.diagnostics.hardware_id = backend.describe()
            self._step_locked(self._now())
        self.get_logger().info(f"configured: {backend.describe()}; disabled, 0 A")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the driver (outputs on): requests are driven from now on."""
        with self._lock:
            if self.driver is None:
                return TransitionCallbackReturn.FAILURE
            result = self.driver.enable()
            self._step_locked(self._now())
        if not result.ok:
            self.get_logger().error(f"activate refused: {result.message}")
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info("active: enabled")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """The safe ramp to 0 A, outputs off: inactive."""
        self._ramp_down("deactivated")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """0 A (already, from inactive) and the backend closed: unconfigured."""
        self._release("cleaned up")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """The safe ramp to 0 A, the backend closed; the process exits just after."""
        self._release("shut down")
        if self.exit_on_shutdown:
            self._exit_timer = self.create_timer(EXIT_DELAY_S, self._exit)
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: 0 A at once, the backend closed, back to unconfigured."""
        with self._lock:
            if self.driver is not None and not self.driver.closed:
                self.driver.emergency_stop("lifecycle transition failed")
                self.driver.shutdown()
            self.driver = None
        self.get_logger().error("a lifecycle transition failed: 0 A, backend closed")
        return TransitionCallbackReturn.SUCCESS

    def _lifecycle_label(self) -> str:
        return str(self._state_machine.current_state[1])

    def _exit(self) -> None:
        if self._exit_timer is not None:
            self._exit_timer.cancel()
        self.context.try_shutdown()  # spin ends with ExternalShutdownException: exit 0

    # -- stepping and publishing ----------------------------------------------------------
    def _step_locked(self, t: float) -> DriverState | None:
        """Step the driver at ``t`` (the lock held); an error latches the e-stop."""
        driver = self.driver
        if driver is None or driver.closed:
            return None
        try:
            state = driver.step(t)
        except AmscrError as err:
            self.get_logger().error(f"driver step failed: {err}; emergency stop")
            driver.emergency_stop(f"driver step failed: {err}")
            state = driver.step(t)
        self._last_state = state
        self._last_step_t = t
        return state

    def _publish(self, state: DriverState) -> None:
        stamp = self.get_clock().now().to_msg()
        if common.publish(
            self,
            self._pub_currents,
            convert.coil_currents(state, stamp, STATE_CODES[state.state]),
        ):
            self._published.tick()
        h = state.field_a_per_m
        mag, phi = applied_magnitude_direction(float(h[0]), float(h[1]), self._direction_ref)
        common.publish(self, self._pub_field, convert.field_state(h, mag, phi, stamp))

    def _on_step(self) -> None:
        with self._lock:
            if self._closed:
                return
            t = self._now()
            last = self._last_step_t
            if last is not None and t - last < 0.5 * self._period_s:
                return  # a request has just stepped and published
            state = self._step_locked(t)
        if state is not None:
            self._publish(state)

    def _on_request(self, msg: FieldRequest) -> None:
        with self._lock:
            if self._closed:
                return
            if self.driver is None:
                self.diagnostics.dropped("field requests (not configured)")
                return
            why = self._accept(float(msg.magnitude_a_per_m), float(msg.direction_rad))
            if why is not None:
                self.diagnostics.dropped("field requests (rejected)")
                self.get_logger().warning(
                    f"field request rejected: {why}", throttle_duration_sec=1.0
                )
                return
            state = self._step_locked(self._now())
        if state is not None:
            self._publish(state)

    def _accept(self, mag: float, phi: float) -> str | None:
        """Hand a request to the driver; why it was rejected, or None."""
        assert self.driver is not None
        max_field = self.config.max_field_a_per_m
        if not math.isfinite(mag):
            return f"magnitude {mag!r} A/m is not finite"
        if not math.isfinite(phi):
            return f"direction {phi!r} rad is not finite"
        if mag < 0.0:
            return f"magnitude {mag:g} A/m is negative"
        if mag > max_field:
            return f"magnitude {mag:g} A/m is above max_field_a_per_m={max_field:g} A/m"
        try:
            limited = self.driver.request_field(mag, phi, self._now())
        except AmscrError as err:  # the driver's own validation: same outcome
            return str(err)
        self._direction_ref = phi
        if bool(limited.saturated):
            self.get_logger().warning(
                f"field request {mag:g} A/m at {math.degrees(phi):.1f} deg needs more than "
                f"{self.config.current_limit_a:g} A: scaled by {float(limited.scale):.3f} "
                "(direction kept)",
                throttle_duration_sec=1.0,
            )
        return None

    # -- services -----------------------------------------------------------------------
    def _enable(self, driver: CoilDriver) -> Transition:
        if self._lifecycle_label() != "active":
            return Transition(
                False,
                f"the node is {self._lifecycle_label()}: activate it first "
                f"({self.get_name()}/change_state)",
                driver.state,
            )
        return driver.enable()

    def _trigger(self, name: str, action: Callable[[CoilDriver], Transition]) -> Any:
        def handle(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            with self._lock:
                if self._closed or self.driver is None or self.driver.closed:
                    response.success = False
                    response.message = (
                        "coil driver is shut down"
                        if self._closed
                        else f"the node is {self._lifecycle_label()}: configure it first"
                    )
                    return response
                result = action(self.driver)
                state = self._step_locked(self._now())
            if state is not None:
                self._publish(state)
            response.success = bool(result.ok)
            response.message = f"{result.message} (state: {result.state.value})"
            if result.ok:  # one call site per severity (rclpy insists)
                self.get_logger().info(f"{name}: {response.message}")
            else:
                self.get_logger().warning(f"{name} refused: {response.message}")
            return response

        return handle

    def _step_rate_problem(self, rate_hz: float) -> str | None:
        """Why ``rate_hz`` cannot feed the supplies' watchdog (scpi backend), or None."""
        watchdog = self._backend_options.get("supply_watchdog_s")
        if not isinstance(watchdog, (int, float)):
            return None
        return step_rate_problem(float(rate_hz), float(watchdog))

    def _check_parameters(self, changed: Sequence[Any]) -> SetParametersResult:
        """Refuse a ``rate_hz`` too slow for the supplies' watchdog (ranges: params.py)."""
        for p in changed:
            if p.name == "rate_hz" and isinstance(p.value, (int, float)):
                why = self._step_rate_problem(float(p.value))
                if why is not None:
                    return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, changed: Sequence[Any]) -> None:
        updates: dict[str, float] = {}
        for p in changed:
            if p.name == "rate_hz":
                self._rate_hz = float(p.value)
                self._period_s = 1.0 / self._rate_hz
                self._step_timer.timer_period_ns = int(round(1e9 * self._period_s))
                self._published.configured_hz = self._rate_hz
            elif p.name in ("ramp_tau_s", "command_timeout_s"):
                updates[p.name] = float(p.value)
        if updates:
            with self._lock:
                self.config = dataclasses.replace(
                    self.config,
                    ramp_tau_s=updates.get("ramp_tau_s", self.config.ramp_tau_s),
                    command_timeout_s=updates.get(
                        "command_timeout_s", self.config.command_timeout_s
                    ),
                )
                if self.driver is not None:
                    self.driver.config = self.config

    # -- diagnostics ----------------------------------------------------------------------
    def _state_value(self, get: Callable[[DriverState], Any], default: Any = "n/a") -> Any:
        state = self._last_state
        return default if state is None or self.driver is None else get(state)

    def _judge(self) -> tuple[int, str] | None:
        state = self._last_state
        if state is None or self.driver is None:
            return None
        d = common.Diagnostics
        if state.state is DriverMode.ESTOP or state.fault:
            return d.ERROR, (
                f"emergency stop: {state.fault}" if state.fault else "emergency stop latched"
            )
        parts = []
        if state.saturated:
            parts.append(f"saturated (scale {state.saturation_scale:.3f})")
        if state.watchdog_tripped:
            parts.append("watchdog tripped: no request, at 0 A")
        return (d.WARN, "; ".join(parts)) if parts else None

    # -- stopping -----------------------------------------------------------------------
    def _ramp_down(self, what: str) -> DriverState | None:
        """The safe ramp to 0 A and outputs off, publishing every step (the lock held)."""
        with self._lock:
            driver = self.driver
            if driver is None or driver.closed:
                return None
            final = driver.safe_stop(
                self._now, sleep=time.sleep, period_s=SAFE_STOP_PERIOD_S, on_state=self._publish
            )
            self._last_state = final
            self._last_step_t = final.t
        self.get_logger().info(f"{what}: 0 A, outputs off")
        return final

    def _release(self, what: str) -> None:
        self._ramp_down(what)
        with self._lock:
            if self.driver is not None:
                self.driver.shutdown()
            self.driver = None
        self._flush()

    def _flush(self) -> None:
        """Wait until the subscribers have the zero state (the process may end right after)."""
        common.flush_publishers(self, (self._pub_currents, self._pub_field), ACK_TIMEOUT_S)

    def close(self) -> None:
        """Ramp to 0 A, publish the zero state (acknowledged), close the backend. Safe twice.

        :func:`amscr_ros.nodes.common.run_node` calls it after ``spin`` ends (Ctrl-C,
        SIGTERM, an external shutdown) and before the context goes. Further SIGINT and
        SIGTERM are ignored while it runs (it takes at most twice ``safe_ramp_s``), so a
        second Ctrl-C cannot leave the coils on. The timers are not cancelled (that races
        with an executor about to call them); the callbacks return at once once closed.
        """
        with _signals_held():
            with self._lock:
                if self._closed:
                    return
                driver = self.driver
                if driver is not None and not driver.closed:
                    try:
                        self._ramp_down("stopping")
                    finally:
                        driver.shutdown()
                    self._flush()
                self.driver = None
                self._closed = True
        self.get_logger().info("coil driver closed: 0 A, outputs off")


def applied_magnitude_direction(hx: float, hy: float, reference_rad: float) -> tuple[float, float]:
    """In-plane |H| (A/m) and direction (rad) unwrapped near ``reference_rad``; NaN stays NaN.

    The fast scalar form of :func:`amscr_ros.rig.coils.field_magnitude_direction` for the
    node's hot path; a zero field takes the reference as its direction.
    """
    mag = math.hypot(hx, hy)
    if not math.isfinite(mag):
        return math.nan, math.nan
    if mag == 0.0:
        return 0.0, reference_rad
    phi = math.atan2(-hx, hy)
    return mag, phi + 2.0 * math.pi * round((reference_rad - phi) / (2.0 * math.pi))


def _unit(value: float | None, unit: str) -> str:
    return "n/a" if value is None else f"{value:.3f} {unit}"


def _amps(values: Any) -> str:
    return "[" + ", ".join(f"{float(v):.4f}" for v in values) + "]"


class _signals_held:  # noqa: N801 - used as a context manager
    """Ignore SIGINT and SIGTERM inside the block (main thread only), then restore them."""

    def __enter__(self) -> None:
        self._saved: list[tuple[int, Any]] = []
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._saved.append((sig, signal.signal(sig, signal.SIG_IGN)))

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._saved:
            signal.signal(sig, handler)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run amscr_ros coil_driver``."""

    def factory() -> CoilDriverNode:
        node = CoilDriverNode()
        node.exit_on_shutdown = True
        return node

    factory.__name__ = "coil_driver"
    return common.run_node(factory, args)


__all__ = [
    "BACKEND_PARAMETERS",
    "CoilDriverNode",
    "SPECS",
    "STATE_CODES",
    "applied_magnitude_direction",
    "main",
    "specs_for_rig",
]

if __name__ == "__main__":
    raise SystemExit(main())
