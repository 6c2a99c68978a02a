"""Coil driver: states, ramp, watchdog, limits and faults; never more than the limit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from amscr_ros.rig.backends import SimulatedCoilBackend
from amscr_ros.rig.coil_effects import CoilResponse, Thermal
from amscr_ros.rig.coils import CoilCalibration, RigConfig, in_plane_field
from amscr_ros.rig.driver import CoilDriver, DriverMode
from amscr_ros.rig.errors import CoilError, DriverError, RigInputError
from amscr_ros.rig.scene import Scene

LIMIT = 20.0
EXACT = 1e-12
DT = 0.001


def driver(**overrides: object) -> CoilDriver:
    return CoilDriver(config=dataclasses.replace(RigConfig(), **overrides))


def driver_on(effects: dict[str, object], **overrides: object) -> CoilDriver:
    cfg = dataclasses.replace(RigConfig(), **overrides)
    backend = SimulatedCoilBackend(
        scene=Scene(name="t", effects={"coils": effects}), calibration=cfg.calibration
    )
    return CoilDriver(backend, config=cfg)


def run(d: CoilDriver, t0: float, t1: float, *, request: tuple[float, float] | None = None):
    state = None
    for t in np.arange(t0, t1 + 0.5 * DT, DT):
        if request is not None:
            d.request_field(*request, float(t))
        state = d.step(float(t))
    return state


def test_immediate_when_tau_zero() -> None:
    d = driver(ramp_tau_s=0.0)
    assert d.state is DriverMode.DISABLED and d.enable().ok
    d.request_field(30_000.0, 0.0, 0.0)
    s = d.step(0.0)
    np.testing.assert_allclose(s.commanded_a, [0.0, 12.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(s.measured_a, s.commanded_a)
    np.testing.assert_allclose(s.field_a_per_m, in_plane_field(30_000.0, 0.0), atol=1e-9)
    assert not s.saturated and s.saturation_scale == 1.0 and s.state is DriverMode.ENABLED


def test_ramp_matches_exponential() -> None:
    tau = 0.05
    d = driver(ramp_tau_s=tau, command_timeout_s=math.inf)
    d.enable()
    d.request_field(30_000.0, math.pi / 2, 0.0)  # I = (-12, 0, 0)
    d.step(0.0)
    for t in np.arange(1, 301) * DT:
        s = d.step(float(t))
        assert s.commanded_a[0] == pytest.approx(-12.0 * (1.0 - math.exp(-t / tau)), rel=1e-9)
    assert s.commanded_a[0] == pytest.approx(-12.0, rel=1e-2)  # 6 tau


def test_watchdog_takes_the_safe_ramp_to_exactly_zero() -> None:
    tau, timeout, safe = 0.02, 0.5, 0.1
    d = driver(ramp_tau_s=tau, command_timeout_s=timeout, safe_ramp_s=safe)
    d.enable()
    d.request_field(30_000.0, 0.0, 0.0)
    s = run(d, 0.0, 0.5)
    assert not s.watchdog_tripped and s.commanded_a[1] == pytest.approx(12.0)
    held = s.commanded_a[1]
    s = d.step(0.5 + DT)
    assert s.watchdog_tripped and np.all(s.target_a == 0.0) and s.stopping
    t0 = s.t  # the ramp starts at the first step after the timeout
    s = run(d, t0 + DT, t0 + 0.05)
    assert s.commanded_a[1] == pytest.approx(held * (1.0 - (s.t - t0) / safe), rel=1e-9)
    s = run(d, s.t + DT, t0 + safe)
    assert np.all(s.commanded_a == 0.0) and s.watchdog_tripped  # exactly 0 A at safe_ramp_s
    assert s.output_on and s.state is DriverMode.ENABLED  # on at 0 A until the next request
    d.request_field(30_000.0, 0.0, s.t)
    s = d.step(s.t + DT)
    assert not s.watchdog_tripped and s.target_a[1] == pytest.approx(12.0)


@pytest.mark.parametrize("tau", [0.0, 0.05, 60.0])
def test_safe_ramp_does_not_depend_on_ramp_tau(tau: float) -> None:
    """Issue 8: with ramp_tau_s at 60 s the watchdog took 277 s to reach 1 %."""
    d = driver(ramp_tau_s=tau, command_timeout_s=0.2, safe_ramp_s=0.2)
    d.enable()
    d.request_field(30_000.0, 0.4, 0.0)
    d._commanded = d._requested.copy()  # as if the slow ramp had got there
    s = d.step(0.0)
    s = run(d, DT, 0.2 + 0.2 + 2 * DT)  # timeout, then at most the safe ramp
    assert s.watchdog_tripped and np.all(s.commanded_a == 0.0)


def test_disable_takes_the_safe_ramp_then_switches_off() -> None:
    d = driver(ramp_tau_s=0.1, safe_ramp_s=0.05)
    d.enable()
    run(d, 0.0, 0.2, request=(30_000.0, 0.3))
    assert d.backend.output_on
    start = d.commanded_a
    assert d.disable().ok and d.state is DriverMode.DISABLED
    s = d.step(0.2 + 0.025)
    np.testing.assert_allclose(s.commanded_a, 0.5 * start, rtol=1e-9)  # halfway down the line
    assert s.output_on and s.stopping
    s = d.step(0.2 + 0.05)
    assert np.all(s.commanded_a == 0.0) and not s.output_on and not d.backend.output_on
    d.request_field(30_000.0, 0.3, 0.3)  # accepted but not driven while disabled
    assert np.all(d.step(0.3).commanded_a == 0.0)


def test_no_current_flows_before_enable() -> None:
    d = driver(ramp_tau_s=0.0)
    d.request_field(40_000.0, 1.0, 0.0)
    for k in range(50):
        s = d.step(k * DT)
        assert np.all(s.commanded_a == 0.0) and np.all(s.measured_a == 0.0)
        assert not s.output_on and s.state is DriverMode.DISABLED
    assert not d.backend.output_on


def test_safe_stop_ends_at_zero_with_outputs_off() -> None:
    d = driver(ramp_tau_s=0.0, safe_ramp_s=0.1)
    d.enable()
    d.request_field(30_000.0, 1.0, 0.0)
    d.step(0.0)
    clock = {"t": 0.0}
    seen = []

    def sleep(dt: float) -> None:
        clock["t"] += dt

    final = d.safe_stop(lambda: clock["t"], sleep=sleep, period_s=0.01, on_state=seen.append)
    assert final.at_zero and not final.output_on and final.state is DriverMode.DISABLED
    assert seen[-1] is final and any(0.0 < np.max(np.abs(x.commanded_a)) for x in seen)
    assert clock["t"] == pytest.approx(0.1, abs=0.011)  # the safe ramp, not ramp_tau_s
    mags = [float(np.max(np.abs(x.commanded_a))) for x in seen]
    assert all(a >= b for a, b in zip(mags, mags[1:], strict=False))  # monotone down
    frozen = driver(safe_ramp_s=0.1)  # a clock that never moves: 0 A after the deadline
    frozen.enable()
    frozen.request_field(30_000.0, 1.0, 0.0)
    frozen.step(0.0)
    calls = {"n": 0}

    def stuck() -> float:
        calls["n"] += 1
        return 0.0 if calls["n"] < 3 else 1.0

    assert frozen.safe_stop(stuck, sleep=lambda dt: None).at_zero
    assert driver().safe_stop(lambda: 0.0, sleep=lambda dt: None).at_zero  # nothing on


def test_overcurrent_on_measured_latches() -> None:
    class Hot(SimulatedCoilBackend):
        extra = 0.0

        def measured_currents(self, t: float) -> np.ndarray:
            return super().measured_currents(t) + np.array([0.0, self.extra, 0.0])

    cfg = RigConfig()
    backend = Hot(calibration=cfg.calibration)
    d = CoilDriver(backend, config=cfg)
    d.enable()
    d.request_field(50_000.0, 0.0, 0.0)  # 20 A in coil y
    cfg_tau = dataclasses.replace(cfg, ramp_tau_s=0.0)
    d.config = cfg_tau
    backend.extra = 0.19  # sensor noise within the 0.2 A margin: fine
    s = d.step(0.0)
    assert s.state is DriverMode.ENABLED and s.measured_a[1] == pytest.approx(20.19)
    backend.extra = 0.25  # 20.25 A measured: trips
    s = d.step(0.001)
    assert s.state is DriverMode.ESTOP and "over-current: coil y measured 20.25 A" in s.fault
    assert "limit 20 A + margin 0.2 A" in s.fault
    assert np.all(s.commanded_a == 0.0) and not s.output_on
    backend.extra = 0.0
    assert not d.enable().ok  # latched
    assert d.reset().ok and d.enable().ok
    backend.extra = math.nan
    s = d.step(0.002)
    assert s.state is DriverMode.ESTOP and "not finite" in s.fault


class SwitchesOff(SimulatedCoilBackend):
    """A supply that switches its outputs off by itself (an interlock), without a word."""

    off_at: float = math.inf

    def measured_currents(self, t: float) -> np.ndarray:
        return np.zeros(3) if t >= self.off_at else super().measured_currents(t)


def test_a_supply_that_switches_itself_off_latches_a_tracking_fault() -> None:
    cfg = dataclasses.replace(RigConfig(), ramp_tau_s=0.0, command_timeout_s=math.inf)
    backend = SwitchesOff(calibration=cfg.calibration)
    d = CoilDriver(backend, config=cfg)
    d.enable()
    s = run(d, 0.0, 0.5, request=(30_000.0, 0.0))  # 12 A in coil y, tracked
    assert s.state is DriverMode.ENABLED and s.fault is None
    backend.off_at = 0.6
    s = run(d, 0.501, 0.6 - DT, request=(30_000.0, 0.0))
    assert s.state is DriverMode.ENABLED
    s = d.step(0.6)  # settled long ago: at once
    assert s.state is DriverMode.ESTOP
    assert s.fault == "coil y: measured 0 A, commanded 12 A (supply output off or limited?)"
    assert s.at_zero and not s.output_on and not backend.output_on
    assert not d.enable().ok  # latched


def test_a_supply_at_its_voltage_limit_trips_once_settled_not_during_the_ramp() -> None:
    # 10 V on 2 ohm: at most 5 A flows; a 12 A request is "limited" by the supply
    d = driver_on(
        {"coil_response": CoilResponse(resistance_ohm=2.0, supply_voltage_v=10.0)},
        ramp_tau_s=0.0,
        command_timeout_s=math.inf,
    )
    d.enable()
    settle = d.config.tracking_settle_s
    s = run(d, 0.0, settle - 2 * DT, request=(30_000.0, 0.0))
    assert s.state is DriverMode.ENABLED  # the step just happened: L/R lag allowed
    s = run(d, settle - DT, settle + 2 * DT, request=(30_000.0, 0.0))
    assert s.state is DriverMode.ESTOP
    assert "coil y: measured 4.9" in s.fault and "commanded 12 A" in s.fault


def test_the_tracking_tolerance_is_absolute_plus_relative() -> None:
    class Offset(SimulatedCoilBackend):
        offset = 0.0

        def measured_currents(self, t: float) -> np.ndarray:
            return super().measured_currents(t) + np.array([0.0, self.offset, 0.0])

    cfg = dataclasses.replace(RigConfig(), ramp_tau_s=0.0, command_timeout_s=math.inf)
    backend = Offset(calibration=cfg.calibration)
    d = CoilDriver(backend, config=cfg)
    d.enable()
    allowed = cfg.tracking_tolerance_a + cfg.tracking_tolerance_rel * 12.0  # 1.1 A at 12 A
    backend.offset = -(allowed - 0.01)
    s = run(d, 0.0, 0.5, request=(30_000.0, 0.0))
    assert s.state is DriverMode.ENABLED
    backend.offset = -(allowed + 0.01)
    s = d.step(0.501)
    assert s.state is DriverMode.ESTOP and "(supply output off or limited?)" in s.fault


@pytest.mark.parametrize("scene", ["realistic", "noisy_coils"])
def test_the_tracking_check_stays_quiet_on_the_shipped_coil_scenes(scene: str) -> None:
    from amscr_ros.rig.scene import load_scene

    cfg = RigConfig()
    backend = SimulatedCoilBackend.from_config(cfg, scene=load_scene(scene))
    d = CoilDriver(backend, config=cfg)
    d.enable()
    t = 0.0
    # steps at full scale, direction jumps, a slow sweep and the safe ramp down
    for mag, phi, dur in ((50_000.0, 0.0, 0.3), (50_000.0, math.pi, 0.3), (30_000.0, 2.0, 0.3)):
        s = run(d, t, t + dur, request=(mag, phi))
        t = s.t + DT
        assert s.state is DriverMode.ENABLED, s.fault
    for phi in np.linspace(0.0, 2 * math.pi, 400):
        d.request_field(30_000.0, float(phi), t)
        s = d.step(t)
        t += DT
    assert s.state is DriverMode.ENABLED, s.fault
    d.disable()
    s = run(d, t, t + 0.3)
    assert s.state is DriverMode.DISABLED and s.fault is None and s.at_zero


def test_estop_latches_and_zeroes_until_reset() -> None:
    d = driver(ramp_tau_s=0.0)
    d.enable()
    d.request_field(40_000.0, 1.0, 0.0)
    assert np.any(d.step(0.0).commanded_a != 0.0)
    assert d.emergency_stop().ok and d.state is DriverMode.ESTOP
    np.testing.assert_array_equal(
        d.backend.measured_currents(0.0), np.zeros(3)
    )  # at once, before any step
    assert not d.enable().ok and not d.disable().ok
    hint = "reset the driver (coil_driver/reset service, or CoilDriver.reset()) first"
    assert d.enable().message == f"emergency stop latched (e-stop); {hint}"
    assert d.disable().message == f"emergency stop latched; {hint}"
    d.request_field(40_000.0, 1.0, 0.01)
    s = d.step(0.01)
    assert s.state is DriverMode.ESTOP and np.all(s.commanded_a == 0.0)
    assert d.reset().ok and d.state is DriverMode.DISABLED
    assert np.all(d.step(0.02).commanded_a == 0.0)
    d.enable()
    assert np.all(d.step(0.03).requested_a == 0.0)  # reset dropped the old request
    d.request_field(40_000.0, 1.0, 0.04)
    assert np.any(d.step(0.04).commanded_a != 0.0)


def test_saturation_scales_and_keeps_direction() -> None:
    d = driver(
        calibration=CoilCalibration.diagonal(1500.0),
        working_field_a_per_m=20_000.0,
        ramp_tau_s=0.0,
    )
    d.enable()
    phi = 0.4
    limited = d.request_field(50_000.0, phi, 0.0)
    s = d.step(0.0)
    assert s.saturated and bool(limited.saturated)
    assert np.max(np.abs(s.commanded_a)) == pytest.approx(LIMIT)
    expected_scale = LIMIT / (50_000.0 / 1500.0 * math.cos(phi))
    assert s.saturation_scale == pytest.approx(expected_scale)
    phi_out = math.atan2(-s.field_a_per_m[0], s.field_a_per_m[1])
    assert phi_out == pytest.approx(phi, abs=1e-12)


@pytest.mark.parametrize(
    ("mag", "phi", "match"),
    [
        (np.nan, 0.0, "field magnitude must be a finite number"),
        (np.inf, 0.0, "field magnitude must be a finite number"),
        (-1.0, 0.0, r"field magnitude must be in \[0, 50000\] A/m, got -1"),
        (50_001.0, 0.0, r"in \[0, 50000\] A/m"),
        (1e300, 0.0, r"in \[0, 50000\] A/m"),
        (1000.0, np.nan, "field direction must be a finite number"),
        (1000.0, -np.inf, "field direction must be a finite number"),
        ("30000", 0.0, "field magnitude must be a number"),
        (True, 0.0, "field magnitude must be a number"),
    ],
)
def test_invalid_requests_raise_and_keep_target(mag: object, phi: object, match: str) -> None:
    d = driver(ramp_tau_s=0.0)
    d.enable()
    d.request_field(30_000.0, 0.0, 0.0)
    with pytest.raises(CoilError, match=match):
        d.request_field(mag, phi, 0.0)  # type: ignore[arg-type]
    np.testing.assert_allclose(d.step(0.0).commanded_a, [0.0, 12.0, 0.0], atol=1e-12)


def test_random_inputs_never_exceed_limit() -> None:
    rng = np.random.default_rng(6)
    k = np.diag(rng.uniform(1200.0, 3000.0, 3)) + rng.normal(scale=300.0, size=(3, 3))
    cal = CoilCalibration(k)
    work = 0.9 * LIMIT / cal.max_in_plane_current_per_field()
    d = driver_on(
        {
            "coil_response": CoilResponse(
                inductance_h=0.02,
                resistance_ohm=1.0,
                supply_voltage_v=48.0,
                controller_gain_ohm=50.0,
            )
        },
        calibration=cal,
        working_field_a_per_m=min(work, 50_000.0),
        ramp_tau_s=0.003,
        power_limit_w=math.inf,
    )
    bad = [np.nan, np.inf, -np.inf, -1.0, 1e308, -1e-9, 50_000.0001]
    t, saturated = 0.0, 0
    for _ in range(3000):
        t += float(rng.uniform(0.0, 0.01))
        action = rng.integers(0, 10)
        if action == 0:
            (d.enable, d.disable, d.emergency_stop, d.reset)[rng.integers(0, 4)]()
        elif action <= 2:
            with pytest.raises(CoilError):
                d.request_field(float(rng.choice(bad)), float(rng.uniform(-100, 100)), t)
        else:
            d.request_field(float(rng.uniform(0.0, 50_000.0)), float(rng.uniform(-1e3, 1e3)), t)
        if d.state is not DriverMode.ENABLED and rng.integers(0, 3) == 0:
            d.enable()
        s = d.step(t)
        saturated += s.saturated
        assert np.all(np.abs(s.commanded_a) <= LIMIT)
        assert np.all(np.abs(s.requested_a) <= LIMIT)
        assert np.all(np.abs(s.measured_a) <= LIMIT + 1e-9)
    assert saturated > 0  # the random K does saturate some requests


def test_thermal_trip_faults_the_driver() -> None:
    hot = Thermal(
        resistance_ohm=2.0, heat_capacity_j_per_k=10.0, thermal_resistance_k_per_w=0.5, trip_c=60.0
    )
    d = driver_on(
        {"thermal": hot}, ramp_tau_s=0.0, temperature_limit_c=100.0, command_timeout_s=math.inf
    )
    d.enable()
    d.request_field(50_000.0, 0.0, 0.0)  # 20 A in coil y: 800 W, tau 5 s
    s = d.step(0.0)
    t = 0.0
    while s.state is DriverMode.ENABLED and t < 30.0:
        t += 0.05
        s = d.step(t)
    assert s.state is DriverMode.ESTOP and s.fault is not None
    assert "backend fault: coil over-temperature: coil y" in s.fault
    assert np.all(s.commanded_a == 0.0) and np.all(s.measured_a == 0.0)
    assert not d.enable().ok


def test_driver_temperature_and_power_limits() -> None:
    warm = Thermal(heat_capacity_j_per_k=10.0, thermal_resistance_k_per_w=0.5, trip_c=200.0)
    d = driver_on(
        {"thermal": warm}, ramp_tau_s=0.0, temperature_limit_c=40.0, command_timeout_s=math.inf
    )
    d.enable()
    d.request_field(30_000.0, 0.0, 0.0)
    s = run(d, 0.0, 3.0)
    assert s.state is DriverMode.ESTOP and s.fault.startswith("over-temperature")
    p = driver_on({"coil_response": CoilResponse()}, ramp_tau_s=0.0, power_limit_w=100.0)
    p.enable()
    p.request_field(30_000.0, 0.0, 0.0)  # 12 A in 2 ohm: 288 W once the current is up
    s = run(p, 0.0, 0.2)
    assert s.state is DriverMode.ESTOP and s.fault.startswith("over-power")
    assert p.reset().ok and p.state is DriverMode.DISABLED and p.fault is None


def test_shutdown_zeroes_and_closes() -> None:
    d = driver(ramp_tau_s=0.0)
    d.enable()
    d.request_field(30_000.0, 0.0, 0.0)
    d.step(0.0)
    backend = d.backend
    d.shutdown()
    d.shutdown()
    assert backend.closed and np.all(d.commanded_a == 0.0)
    with pytest.raises(DriverError, match="shut down"):
        d.step(1.0)
    with CoilDriver() as ctx:
        ctx.step(0.0)
    assert ctx.backend.closed


def test_time_must_not_go_back() -> None:
    d = driver()
    d.step(1.0)
    with pytest.raises(RigInputError, match="before the last step"):
        d.step(0.5)
    with pytest.raises(RigInputError, match="finite"):
        d.request_field(1000.0, 0.0, math.nan)
