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


def test_watchdog_ramps_to_zero_until_next_request() -> None:
    tau, timeout = 0.02, 0.5
    d = driver(ramp_tau_s=tau, command_timeout_s=timeout)
    d.enable()
    d.request_field(30_000.0, 0.0, 0.0)
    s = run(d, 0.0, 0.5)
    assert not s.watchdog_tripped and s.commanded_a[1] == pytest.approx(12.0)
    held = s.commanded_a[1]
    s = d.step(0.5 + DT)
    assert s.watchdog_tripped and np.all(s.target_a == 0.0)
    s = run(d, 0.5 + 2 * DT, 0.7)
    assert s.watchdog_tripped
    assert s.commanded_a[1] == pytest.approx(held * math.exp(-(s.t - 0.5) / tau), rel=1e-6)
    d.request_field(30_000.0, 0.0, s.t)
    s = d.step(s.t + DT)
    assert not s.watchdog_tripped and s.target_a[1] == pytest.approx(12.0)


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
    d.request_field(40_000.0, 1.0, 0.01)
    s = d.step(0.01)
    assert s.state is DriverMode.ESTOP and np.all(s.commanded_a == 0.0)
    assert d.reset().ok and d.state is DriverMode.DISABLED
    assert np.all(d.step(0.02).commanded_a == 0.0)
    d.enable()
    assert np.all(d.step(0.03).requested_a == 0.0)  # reset dropped the old request
    d.request_field(40_000.0, 1.0, 0.04)
    assert np.any(d.step(0.04).commanded_a != 0.0)


def test_disable_zeroes_at_once() -> None:
    d = driver(ramp_tau_s=0.1)
    d.enable()
    run(d, 0.0, 0.2, request=(30_000.0, 0.3))
    assert d.disable().ok
    np.testing.assert_array_equal(d.backend.measured_currents(0.2), np.zeros(3))
    assert np.all(d.step(0.2 + DT).commanded_a == 0.0)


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
