"""The coil driver's logic, without ROS: states, field requests, ramps, watchdog, trips.

:class:`CoilDriver` turns field requests (magnitude A/m, direction rad, model.md
convention) into coil currents ``I = K^-1 H``, limits them as a whole vector
(:func:`~amscr_ros.rig.coils.limit_currents`), ramps the commanded currents toward the
target with a first-order lag (``ramp_tau_s``), and sends them to a
:class:`~amscr_ros.rig.backends.CoilBackend`. Time ``t`` (s, monotonic) is passed in;
nothing here reads a clock, so tests, ``amscr coils`` and the ROS node (which calls
:meth:`CoilDriver.step` from a timer and on every request) drive it the same way.

States (:class:`DriverMode`)::

    DISABLED --enable()--> ENABLED --disable()--> DISABLED
    any --emergency_stop() or a fault--> ESTOP --reset()--> DISABLED   (latched)

A new driver is DISABLED with 0 A commanded and the backend's outputs off; only
:meth:`CoilDriver.enable` switches them on.

Ways to zero, each ending at exactly 0 A:

- ``disable()`` and the watchdog (no request for ``command_timeout_s`` while enabled)
  take the *safe ramp*: a straight line from the present currents to 0 A in
  ``safe_ramp_s`` (rig.yaml, at most 0.2 s), whatever ``ramp_tau_s`` is. After a
  ``disable()`` the outputs switch off once 0 A is reached; the watchdog keeps them on
  at 0 A until the next request.
- ``emergency_stop()`` and every fault: 0 A and outputs off at once, latched.
- :meth:`CoilDriver.safe_stop` (clean shutdown): ``disable()``, then step until 0 A.

Trips (latched like the e-stop, with a one-line ``fault``): a backend fault (instrument
error, time-out, lost connection, thermal trip, the supply's watchdog), a coil
temperature above ``temperature_limit_c``, a coil power above ``power_limit_w``, and an
over-current: a *measured* current above ``current_limit_a + overcurrent_margin_a`` (the
margin covers the current sensors' noise; measured currents are reported as measured,
never clipped), and a tracking fault: a measured current that differs from the
commanded one by more than ``tracking_tolerance_a + tracking_tolerance_rel |commanded|``
once the coil has settled (its commanded current has moved slower than that tolerance
per ``tracking_settle_s`` for ``tracking_settle_s``, plus the backend's
``measurement_lag_s``): a supply that
switched itself off (its watchdog, an interlock) or runs into its voltage limit. Every
command sent passes a final per-coil clip to the current limit: no input can make the
driver command more.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from amscr_ros.rig.backends import AXES, BackendStatus, CoilBackend, SimulatedCoilBackend
from amscr_ros.rig.coils import LimitedCurrents, RigConfig, in_plane_field, limit_currents
from amscr_ros.rig.errors import (
    CoilError,
    DriverError,
    RigInputError,
    validate_scalar,
    validate_time,
)

FloatArray = NDArray[np.float64]

RESET_HINT = "reset the driver (coil_driver/reset service, or CoilDriver.reset())"
"""How a refused enable/disable says to leave the e-stop (ROS users and Python alike)."""


class DriverMode(str, enum.Enum):
    """Driver states; the values are the names used in messages and diagnostics."""

    DISABLED = "disabled"
    ENABLED = "enabled"
    ESTOP = "estop"


@dataclass(frozen=True)
class Transition:
    """Outcome of a state change request (maps onto a std_srvs/Trigger response).

    Attributes
    ----------
    ok : bool
        True if the driver is in the requested state afterwards.
    message : str
        One line for the operator.
    state : DriverMode
        The state afterwards.
    """

    ok: bool
    message: str
    state: DriverMode


def _frozen(values: Any) -> FloatArray:
    arr = np.array(values, dtype=np.float64)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class DriverState:
    """Snapshot of the driver after :meth:`CoilDriver.step` (arrays read-only, shape (3,)).

    Attributes
    ----------
    t : float
        Time of the snapshot, s.
    state : DriverMode
        DISABLED, ENABLED or ESTOP.
    requested_a : ndarray
        Currents of the last accepted request after limiting, A (0 if none since reset).
    target_a : ndarray
        What the ramp heads for now, A: ``requested_a``, or 0 when not enabled or when
        the watchdog tripped.
    commanded_a : ndarray
        Currents sent to the backend, A; ``|commanded_a| <= current_limit_a`` always.
    measured_a : ndarray
        Currents the backend reports, A.
    field_a_per_m : ndarray
        Field of the measured currents with the model K, A/m.
    saturated : bool
        The last request needed more than the limit and was scaled down.
    saturation_scale : float
        Factor of that scaling, in (0, 1] (1 if not saturated).
    watchdog_tripped : bool
        No request for ``command_timeout_s``: the target is 0 A until the next request.
    fault : str or None
        Why the driver latched ESTOP (None for a healthy driver or a plain e-stop).
    temperature_c, power_w : float or None
        From the backend status (None where the backend measures none), deg C and W.
    output_on : bool
        The driver has the backend's outputs switched on.
    stopping : bool
        The safe ramp to 0 A is running (after ``disable()`` or the watchdog).
    """

    t: float
    state: DriverMode
    requested_a: FloatArray
    target_a: FloatArray
    commanded_a: FloatArray
    measured_a: FloatArray
    field_a_per_m: FloatArray
    saturated: bool
    saturation_scale: float
    watchdog_tripped: bool
    fault: str | None
    temperature_c: float | None = None
    power_w: float | None = None
    output_on: bool = False
    stopping: bool = False

    @property
    def at_zero(self) -> bool:
        """Every commanded current is exactly 0 A."""
        return not bool(np.any(self.commanded_a))


class CoilDriver:
    """ROS-free coil driver: states, requests, ramps, watchdog, limits and trips.

    Parameters
    ----------
    backend : CoilBackend, optional
        The amplifiers; default an ideal :class:`SimulatedCoilBackend` with the
        config's calibration and limits.
    config : RigConfig, optional
        Calibration and limits (``config/rig.yaml``); default :class:`RigConfig`.
    """

    def __init__(
        self, backend: CoilBackend | None = None, *, config: RigConfig | None = None
    ) -> None:
        self.config = config if config is not None else RigConfig()
        if not isinstance(self.config, RigConfig):
            raise RigInputError(f"config must be a RigConfig, got {type(self.config).__name__}")
        self.backend: CoilBackend = (
            backend
            if backend is not None
            else SimulatedCoilBackend(
                calibration=self.config.calibration,
                current_limit_a=self.config.current_limit_a,
                overcurrent_margin_a=self.config.overcurrent_margin_a,
            )
        )
        self._limit = self.config.current_limit_a
        self._mode = DriverMode.DISABLED
        self._fault: str | None = None
        self._t: float | None = None
        self._closed = False
        self._requested = np.zeros(3)
        self._last_request_t: float | None = None
        self._saturated = False
        self._scale = 1.0
        self._commanded = np.zeros(3)
        self._output_on = False
        # the safe ramp: from these currents at this time to 0 A in safe_ramp_s
        self._stop_from: FloatArray | None = None
        self._stop_t0: float | None = None
        # the tracking check: per coil, when its commanded current last moved fast (the
        # commanded currents and the time of the last check)
        self._moved_t: list[float | None] = [None, None, None]
        self._prev_commanded = [0.0, 0.0, 0.0]
        self._prev_t: float | None = None
        lag = getattr(self.backend, "measurement_lag_s", 0.0)
        self._settle_s = self.config.tracking_settle_s + (
            float(lag) if isinstance(lag, (int, float)) and math.isfinite(lag) else 0.0
        )

    # -- properties --------------------------------------------------------------------
    @property
    def state(self) -> DriverMode:
        """Current state."""
        return self._mode

    @property
    def fault(self) -> str | None:
        """The latched fault text, if any."""
        return self._fault

    @property
    def commanded_a(self) -> FloatArray:
        """Currents last sent to the backend, A, shape (3,) (a copy)."""
        return self._commanded.copy()

    @property
    def output_on(self) -> bool:
        """The driver has switched the backend's outputs on."""
        return self._output_on

    @property
    def closed(self) -> bool:
        """True after :meth:`shutdown`."""
        return self._closed

    # -- transitions -------------------------------------------------------------------
    def enable(self) -> Transition:
        """DISABLED -> ENABLED: outputs on. Refused while ESTOP is latched (reset first)."""
        self._check_open("enable")
        if self._mode is DriverMode.ESTOP:
            why = self._fault or "e-stop"
            return Transition(
                False, f"emergency stop latched ({why}); {RESET_HINT} first", self._mode
            )
        if self._mode is DriverMode.ENABLED:
            return Transition(True, "already enabled", self._mode)
        self._mode = DriverMode.ENABLED
        self._stop_from = self._stop_t0 = None
        if self._t is not None:
            self._set_output(True, self._t)
        return Transition(True, "enabled", self._mode)

    def disable(self) -> Transition:
        """ENABLED -> DISABLED: the safe ramp to 0 A, then outputs off. ESTOP stays latched."""
        self._check_open("disable")
        if self._mode is DriverMode.ESTOP:
            return Transition(False, f"emergency stop latched; {RESET_HINT} first", self._mode)
        if self._mode is DriverMode.DISABLED:
            return Transition(True, "already disabled", self._mode)
        self._mode = DriverMode.DISABLED
        self._begin_stop()
        return Transition(
            True, f"disabled; ramping to 0 A in {self.config.safe_ramp_s:g} s", self._mode
        )

    def emergency_stop(self, reason: str | None = None) -> Transition:
        """Latch ESTOP from any state: 0 A and outputs off at once (at the last known time).

        Parameters
        ----------
        reason : str, optional
            Stored as the fault text (None for an operator e-stop).
        """
        self._check_open("emergency_stop")
        self._latch(reason)
        return Transition(
            True, "emergency stop latched" + (f": {reason}" if reason else ""), self._mode
        )

    def reset(self) -> Transition:
        """Leave ESTOP (or any state) to DISABLED; clears the fault and the last request."""
        self._check_open("reset")
        self._mode = DriverMode.DISABLED
        self._fault = None
        self._requested = np.zeros(3)
        self._last_request_t = None
        self._saturated, self._scale = False, 1.0
        self._stop_from = self._stop_t0 = None
        self._moved_t = [None, None, None]  # the tracking check settles afresh
        self._zero_now()
        return Transition(True, "reset; disabled", self._mode)

    # -- requests and stepping -----------------------------------------------------------
    def request_field(
        self, magnitude_a_per_m: float, direction_rad: float, t: float
    ) -> LimitedCurrents:
        """Ask for an in-plane field ``|H| (-sin phi, cos phi, 0)``; takes effect in :meth:`step`.

        Parameters
        ----------
        magnitude_a_per_m : float
            |H|, A/m, in [0, ``config.max_field_a_per_m``].
        direction_rad : float
            phi, rad (any finite value; model.md convention).
        t : float
            Time of the request, s (not before the last step); feeds the watchdog.

        Returns
        -------
        LimitedCurrents
            The target currents (A, shape (3,)), the scale and the saturated flag.

        Raises
        ------
        CoilError
            Non-finite or out-of-range magnitude or direction; the request is dropped
            and the previous target kept.
        """
        self._check_open("request_field")
        mag, phi = magnitude_a_per_m, direction_rad
        if not (  # the hot path: plain floats in range; anything else is validated
            type(mag) is float
            and type(phi) is float
            and 0.0 <= mag <= self.config.max_field_a_per_m
            and math.isfinite(phi)
        ):
            mag = validate_scalar(
                "field magnitude",
                magnitude_a_per_m,
                low=0.0,
                high=self.config.max_field_a_per_m,
                unit="A/m",
                error=CoilError,
            )
            phi = validate_scalar("field direction", direction_rad, unit="rad", error=CoilError)
        t = self._check_time(t, "request_field")
        currents = self.config.calibration.currents(in_plane_field(mag, phi))
        limited = limit_currents(currents, self._limit)
        self._requested = np.asarray(limited.currents_a, dtype=np.float64).copy()
        self._saturated = bool(limited.saturated)
        self._scale = float(limited.scale)
        self._last_request_t = t
        if self._mode is DriverMode.ENABLED:
            self._stop_from = self._stop_t0 = None  # a fresh request ends the watchdog's ramp
        return limited

    def step(self, t: float) -> DriverState:
        """Advance to time ``t`` (s): ramps and watchdog, command, measure, check the trips.

        Returns
        -------
        DriverState
            The snapshot after commanding.
        """
        self._check_open("step")
        t = self._check_time(t, "step")
        dt = 0.0 if self._t is None else t - self._t
        self._t = t
        cfg = self.config
        watchdog = (
            self._last_request_t is not None and t - self._last_request_t > cfg.command_timeout_s
        )
        if self._mode is DriverMode.ENABLED and not watchdog:
            target = self._requested
            tau = cfg.ramp_tau_s
            alpha = 1.0 if tau == 0.0 else -math.expm1(-dt / tau)
            commanded = self._commanded + alpha * (target - self._commanded)
        elif self._mode is DriverMode.ESTOP:
            target = commanded = np.zeros(3)
        else:  # disabled, or the watchdog: the safe ramp to exactly 0 A
            target = np.zeros(3)
            if self._stop_from is None:
                self._begin_stop()
            commanded = self._safe_ramp(t)
        self._send(commanded, t)
        if self._mode is DriverMode.ENABLED and not self._output_on:
            self._set_output(True, t)
        elif self._mode is DriverMode.DISABLED and self._output_on and not np.any(self._commanded):
            self._set_output(False, t)  # the ramp is done: outputs off
        measured = np.asarray(self.backend.measured_currents(t), dtype=np.float64)
        status = self.backend.status(t)
        if self._check_trips(status, measured):  # latched now: zeroed, measure again
            measured = np.asarray(self.backend.measured_currents(t), dtype=np.float64)
            target = np.zeros(3)
        return DriverState(
            t=t,
            state=self._mode,
            requested_a=_frozen(self._requested),
            target_a=_frozen(target),
            commanded_a=_frozen(self._commanded),
            measured_a=_frozen(measured),
            field_a_per_m=_frozen(cfg.calibration.matrix @ measured),
            saturated=self._saturated,
            saturation_scale=self._scale,
            watchdog_tripped=bool(watchdog and self._mode is DriverMode.ENABLED),
            fault=self._fault,
            temperature_c=status.temperature_c,
            power_w=status.power_w,
            output_on=self._output_on,
            stopping=self._stop_from is not None and bool(np.any(self._commanded)),
        )

    def safe_stop(
        self,
        now: Callable[[], float],
        *,
        sleep: Callable[[float], None],
        period_s: float = 0.005,
        on_state: Callable[[DriverState], None] | None = None,
    ) -> DriverState:
        """Bring the coils to 0 A through the safe ramp and switch the outputs off.

        ``disable()`` (nothing to do in ESTOP: already 0 A), then :meth:`step` every
        ``period_s`` until the commanded currents are exactly 0 A, which takes
        ``safe_ramp_s``; should the clock stall (a simulated time that stopped), 0 A is
        commanded at once after twice that, counted in sleeps. Every clean stop
        (``amscr coils``; the node's deactivate, cleanup, shutdown, SIGINT and SIGTERM)
        runs this before :meth:`shutdown`.

        Parameters
        ----------
        now : callable
            The clock, s (monotonic; the same one the driver was stepped with).
        sleep : callable
            Waits the given number of seconds (``time.sleep``).
        period_s : float
            Time between steps, s.
        on_state : callable, optional
            Called with every state stepped (e.g. to publish it), the last one at 0 A.

        Returns
        -------
        DriverState
            The final state: 0 A commanded, outputs off.
        """
        self._check_open("safe_stop")
        if self._mode is DriverMode.ENABLED:
            self.disable()

        def clock() -> float:
            t = float(now())
            if not math.isfinite(t):
                raise RigInputError(f"safe_stop: the clock gave {t!r} s")
            return max(t, self._t if self._t is not None else t)

        budget_s = 2.0 * self.config.safe_ramp_s
        deadline = clock() + budget_s
        slept = 0.0  # a second bound that does not trust the clock (a stalled sim time)
        while True:
            t = clock()
            if (t > deadline or slept > budget_s) and self._mode is not DriverMode.ESTOP:
                self._stop_from = np.zeros(3)  # the clock stalled: zero at once
            state = self.step(t)
            if on_state is not None:
                on_state(state)
            if state.at_zero and not state.output_on:
                return state
            sleep(period_s)
            slept += period_s

    def shutdown(self) -> None:
        """Command 0 A at once, switch the outputs off and close the backend. Safe twice."""
        if self._closed:
            return
        self._mode = DriverMode.DISABLED if self._mode is not DriverMode.ESTOP else self._mode
        self._zero_now()
        self.backend.close()
        self._closed = True

    def __enter__(self) -> CoilDriver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    # -- internals -----------------------------------------------------------------------
    def _check_open(self, what: str) -> None:
        if self._closed:
            raise DriverError(f"{what}: the coil driver is shut down")

    def _check_time(self, t: Any, what: str) -> float:
        t = validate_time(what, t)
        if self._t is not None and t < self._t:
            raise RigInputError(f"{what}: time t={t!r} s is before the last step at {self._t!r} s")
        return float(t)

    def _begin_stop(self) -> None:
        self._stop_from = self._commanded.copy()
        self._stop_t0 = self._t

    def _safe_ramp(self, t: float) -> FloatArray:
        """The safe ramp at ``t``: a straight line to exactly 0 A in ``safe_ramp_s``."""
        start = self._stop_from if self._stop_from is not None else np.zeros(3)
        t0 = self._stop_t0 if self._stop_t0 is not None else t
        left = 1.0 - (t - t0) / self.config.safe_ramp_s
        if left <= 1e-9 or not np.any(start):  # 1e-9: the end time despite float round-off
            return np.zeros(3)
        return start * left

    def _check_trips(self, status: BackendStatus, measured: FloatArray) -> bool:
        """Latch ESTOP on a fault, over-temperature, over-power or over-current; True if now."""
        if self._mode is DriverMode.ESTOP:
            return False
        cfg = self.config
        reason = None
        trip_a = self._limit + cfg.overcurrent_margin_a
        values = measured.tolist()
        peak = [abs(v) for v in values]
        if status.fault is not None:
            reason = f"backend fault: {status.fault}"
        elif not all(math.isfinite(v) for v in values):
            reason = f"measured currents not finite: {values} A"
        elif max(peak) > trip_a:
            k = peak.index(max(peak))
            reason = (
                f"over-current: coil {AXES[k]} measured {measured[k]:.4g} A, beyond the limit "
                f"{self._limit:g} A + margin {cfg.overcurrent_margin_a:g} A"
            )
        elif status.temperature_c is not None and status.temperature_c > cfg.temperature_limit_c:
            reason = (
                f"over-temperature: {status.temperature_c:.1f} degC "
                f"> limit {cfg.temperature_limit_c:g} degC"
            )
        elif status.power_w is not None and status.power_w > cfg.power_limit_w:
            reason = f"over-power: {status.power_w:.0f} W > limit {cfg.power_limit_w:g} W"
        else:
            reason = self._check_tracking(values)
        if reason is None:
            return False
        self._latch(reason)
        return True

    def _check_tracking(self, measured: list[float]) -> str | None:
        """A reason if a settled coil's measured current is off its commanded one.

        A coil whose commanded current moves faster than ``tolerance / settle`` (A/s) is
        settling (the lag of the coil and the supply makes the measured one trail by
        rate x lag); it is checked once it has moved slower than that for ``settle``.
        """
        t = self._t
        if t is None:
            return None
        cfg = self.config
        settle = self._settle_s
        commanded = self._commanded.tolist()
        prev, prev_t = self._prev_commanded, self._prev_t
        self._prev_commanded, self._prev_t = commanded, t
        dt = 0.0 if prev_t is None else t - prev_t
        reason = None
        for k in range(3):
            c = commanded[k]
            tol = cfg.tracking_tolerance_a + cfg.tracking_tolerance_rel * abs(c)
            moved = self._moved_t[k]
            if moved is None or abs(c - prev[k]) > tol * dt / settle:
                self._moved_t[k] = t
            elif reason is None and t - moved >= settle and abs(measured[k] - c) > tol:
                reason = (
                    f"coil {AXES[k]}: measured {measured[k]:.4g} A, commanded {c:.4g} A "
                    "(supply output off or limited?)"
                )
        return reason

    def _latch(self, reason: str | None) -> None:
        self._mode = DriverMode.ESTOP
        if reason is not None or self._fault is None:
            self._fault = reason
        self._stop_from = self._stop_t0 = None
        self._zero_now()

    def _zero_now(self) -> None:
        if self._t is not None:
            self._send(np.zeros(3), self._t)
            self._set_output(False, self._t)
        else:
            self._commanded = np.zeros(3)

    def _set_output(self, on: bool, t: float) -> None:
        if on == self._output_on:
            return
        self._output_on = on
        self.backend.set_output(on, t)

    def _send(self, currents: FloatArray, t: float) -> None:
        # The ramp of limited targets stays inside the limit; this clip is the backstop
        # (and anything not finite is 0 A), on plain floats: it runs at every step.
        lim = self._limit
        safe = np.array(
            [min(max(v, -lim), lim) if math.isfinite(v) else 0.0 for v in currents.tolist()]
        )
        self._commanded = safe
        self.backend.command(safe, t)
