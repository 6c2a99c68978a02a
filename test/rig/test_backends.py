"""Simulated coil backend: ideal default, and each coil effect against its analytic model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amscr_ros.rig.backends import (
    BACKENDS,
    BackendStatus,
    CoilBackend,
    SimulatedCoilBackend,
    make_backend,
)
from amscr_ros.rig.coil_effects import (
    CalibrationMismatch,
    CoilResponse,
    CommandLatency,
    CurrentNoise,
    DacQuantization,
    Thermal,
    lr_current_step,
    quantize_currents,
)
from amscr_ros.rig.coils import CoilCalibration
from amscr_ros.rig.errors import BackendError, SceneError
from amscr_ros.rig.scene import Scene, load_scene

EXACT = 1e-12  # closed-form solutions evaluated two ways


def scene_with(*effects: object, seed: int = 0) -> Scene:
    return Scene(name="test", seed=seed, effects={"coils": {e.effect_name: e for e in effects}})  # type: ignore[attr-defined]


def backend_with(
    *effects: object, seed: int = 0, calibration: CoilCalibration | None = None, **options: object
) -> SimulatedCoilBackend:
    """A simulated backend with the outputs switched on at t = 0."""
    b = SimulatedCoilBackend(
        scene=scene_with(*effects, seed=seed), calibration=calibration, **options
    )  # type: ignore[arg-type]
    b.set_output(True, 0.0)
    return b


def test_ideal_backend_builds_nothing() -> None:
    b = make_backend("simulated")
    assert isinstance(b, CoilBackend) and b.parts == () and b.name == "simulated"
    b.set_output(True, 10.0)
    b.command([1.0, -2.0, 3.0], 10.0)
    np.testing.assert_array_equal(b.measured_currents(10.0), [1.0, -2.0, 3.0])
    assert b.status(10.0) == BackendStatus(None, None, None, True) and b.status(10.0).ok
    np.testing.assert_allclose(b.true_field(10.0), [2500.0, -5000.0, 7500.0])


def test_only_named_effects_are_built() -> None:
    b = backend_with(CurrentNoise(sigma_a=0.01))
    assert b.parts == ("current_noise",)
    assert type(b._plant).__name__ == "IdealCoilPlant"  # still the ideal coil
    assert SimulatedCoilBackend(scene=load_scene("ideal")).parts == ()
    noisy = SimulatedCoilBackend(scene=load_scene("noisy_coils"))
    assert set(noisy.parts) == {
        "coil_response",
        "current_noise",
        "dac_quantization",
        "thermal",
        "command_latency",
    }


def test_make_backend_unknown_lists_known() -> None:
    with pytest.raises(
        BackendError, match="unknown coil backend 'hardware'; known backends: scpi, simulated"
    ):
        make_backend("hardware")
    assert BACKENDS["simulated"] is SimulatedCoilBackend


def test_time_never_goes_back_and_closed_rejects() -> None:
    b = backend_with(CommandLatency(delay_s=0.1))
    b.command([1.0, 0.0, 0.0], 1.0)
    b.command(np.zeros(3), 0.5)  # stale stamp: taken at t = 1.0, so it follows the first command
    np.testing.assert_array_equal(b.measured_currents(1.1), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(b.measured_currents(0.2), [0.0, 0.0, 0.0])
    with pytest.raises(BackendError, match="finite"):
        b.command([np.nan, 0, 0], 2.0)
    b.close()
    b.close()
    with pytest.raises(BackendError, match="closed"):
        b.command(np.zeros(3), 2.0)


@pytest.mark.parametrize("command", [10.0, -15.0, 30.0])  # 30 A needs 60 V > 48 V: limited to 24 A
def test_lr_open_loop_matches_analytic(command: float) -> None:
    L, R, V = 0.03, 2.0, 48.0
    b = backend_with(CoilResponse(inductance_h=L, resistance_ohm=R, supply_voltage_v=V))
    b.command([command, 0.0, 0.0], 0.0)
    steady = float(np.clip(R * command, -V, V)) / R
    for t in (0.001, 0.005, 0.015, 0.04, 0.2):
        expected = steady * (1.0 - math.exp(-t * R / L))
        assert b.measured_currents(t)[0] == pytest.approx(expected, rel=EXACT, abs=EXACT)
    assert abs(b.measured_currents(0.2)[0]) <= V / R


def test_lr_current_loop_respects_voltage_limit() -> None:
    L, R, V, kp = 0.03, 2.0, 48.0, 200.0
    params = dict(inductance_h=L, resistance_ohm=R, supply_voltage_v=V, controller_gain_ohm=kp)
    b = backend_with(CoilResponse(**params))
    b.command([15.0, 0.0, 0.0], 0.0)
    # Saturated at +48 V until I reaches the band: I(t) = 24 (1 - exp(-t R / L)).
    band_lo = 15.0 - (V - R * 15.0) / kp
    t_cross = -(L / R) * math.log(1.0 - band_lo / (V / R))
    ts = np.linspace(0.0, 0.03, 301)
    current = np.array([b.measured_currents(t)[0] for t in ts])
    saturated = ts < t_cross
    np.testing.assert_allclose(
        current[saturated], 24.0 * (1.0 - np.exp(-ts[saturated] * R / L)), rtol=EXACT
    )
    # Afterwards: exponential to the command with tau = L / (R + kp).
    after = ~saturated
    expected = 15.0 + (band_lo - 15.0) * np.exp(-(ts[after] - t_cross) * (R + kp) / L)
    np.testing.assert_allclose(current[after], expected, rtol=1e-9)
    # The voltage L dI/dt + R I never exceeds the supply (finite differences, midpoint).
    volts = L * np.diff(current) / np.diff(ts) + R * 0.5 * (current[1:] + current[:-1])
    assert np.max(np.abs(volts)) <= V * (1.0 + 1e-3)
    # Beyond V / R the current settles at V / R.
    assert lr_current_step(0.0, 30.0, 1.0, **params) == pytest.approx(24.0, rel=EXACT)
    assert lr_current_step(24.0, -30.0, 1.0, **params) == pytest.approx(-24.0, rel=EXACT)


def test_lr_steps_compose() -> None:
    params = dict(
        inductance_h=0.02, resistance_ohm=1.5, supply_voltage_v=48.0, controller_gain_ohm=30.0
    )
    one = lr_current_step(-5.0, 18.0, 0.01, **params)
    two = lr_current_step(lr_current_step(-5.0, 18.0, 0.0037, **params), 18.0, 0.0063, **params)
    assert one == pytest.approx(two, rel=1e-12)


def test_dac_quantization_step() -> None:
    q = DacQuantization(bits=16, full_scale_a=20.0)
    assert q.lsb_a == pytest.approx(40.0 / 65536)
    b = backend_with(q)
    rng = np.random.default_rng(4)
    for k, cmd in enumerate(rng.uniform(-19.9, 19.9, size=(50, 3))):
        b.command(cmd, float(k))
        out = b.measured_currents(float(k))
        np.testing.assert_allclose(out / q.lsb_a, np.round(out / q.lsb_a), atol=1e-9)
        assert np.max(np.abs(out - cmd)) <= 0.5 * q.lsb_a + 1e-15
    coarse = backend_with(DacQuantization(bits=4, full_scale_a=8.0))
    coarse.command([0.4, 0.6, 100.0], 0.0)
    np.testing.assert_allclose(coarse.measured_currents(0.0), [0.0, 1.0, 7.0])


def test_current_noise_seeded_and_sized() -> None:
    b1, b2 = (
        backend_with(CurrentNoise(sigma_a=0.01), seed=5),
        backend_with(CurrentNoise(sigma_a=0.01), seed=5),
    )
    for b in (b1, b2):
        b.command([5.0, 0.0, -5.0], 0.0)
    s1 = np.array([b1.measured_currents(0.001 * k) for k in range(2000)])
    s2 = np.array([b2.measured_currents(0.001 * k) for k in range(2000)])
    np.testing.assert_array_equal(s1, s2)
    assert np.std(s1 - [5.0, 0.0, -5.0], axis=0) == pytest.approx([0.01] * 3, rel=0.1)
    np.testing.assert_array_equal(
        b1.actual_currents(2.0), [5.0, 0.0, -5.0]
    )  # the field is not noisy


def test_thermal_matches_analytic_and_trips() -> None:
    th = Thermal(
        resistance_ohm=2.0,
        heat_capacity_j_per_k=100.0,
        thermal_resistance_k_per_w=0.1,
        ambient_c=25.0,
        trip_c=80.0,
    )
    b = backend_with(th)
    b.command([15.0, 0.0, 0.0], 0.0)  # 450 W in coil x: T_ss = 70 degC, tau = 10 s
    for t in (1.0, 5.0, 20.0):
        st = b.status(t)
        assert st.temperature_c == pytest.approx(
            25.0 + 45.0 * (1.0 - math.exp(-t / 10.0)), rel=EXACT
        )
        assert st.power_w == pytest.approx(450.0) and st.fault is None
    b.command([20.0, 0.0, 0.0], 20.0)  # 800 W: T_ss = 105 degC > 80 degC trip
    st = b.status(60.0)
    assert st.temperature_c > 80.0
    assert st.fault is not None and "coil over-temperature: coil x" in st.fault


def test_latency_delays_commands() -> None:
    b = backend_with(CommandLatency(delay_s=0.005))
    b.command([1.0, 2.0, 3.0], 0.0)
    b.command([4.0, 5.0, 6.0], 0.002)
    np.testing.assert_array_equal(b.measured_currents(0.0049), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(b.measured_currents(0.005), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(b.measured_currents(0.0069), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(b.measured_currents(0.007), [4.0, 5.0, 6.0])


def test_latency_with_lr_integrates_piecewise() -> None:
    params = dict(inductance_h=0.03, resistance_ohm=2.0, supply_voltage_v=48.0)
    b = backend_with(CommandLatency(delay_s=0.01), CoilResponse(**params))
    b.command([10.0, 0.0, 0.0], 0.0)
    b.command([0.0, 0.0, 0.0], 0.005)
    # on from 0.01 to 0.015, off afterwards
    i_on = lr_current_step(0.0, 10.0, 0.005, controller_gain_ohm=0.0, **params)
    expected = lr_current_step(i_on, 0.0, 0.02, controller_gain_ohm=0.0, **params)
    assert b.measured_currents(0.035)[0] == pytest.approx(expected, rel=EXACT)


def test_calibration_mismatch_changes_true_field() -> None:
    mm = CalibrationMismatch(
        gain_error=(0.02, -0.01, 0.0),
        cross_coupling=((0.0, 0.03, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    )
    b = backend_with(mm)
    b.command([10.0, 10.0, 0.0], 0.0)
    np.testing.assert_allclose(
        b.true_field(0.0), [2500.0 * (10.2 + 0.3), 2500.0 * 9.9, 0.0], rtol=EXACT
    )
    np.testing.assert_array_equal(
        b.measured_currents(0.0), [10.0, 10.0, 0.0]
    )  # sensors see currents only
    rot = backend_with(CalibrationMismatch(rotation_z_rad=math.pi / 2))
    rot.command([0.0, 4.0, 0.0], 0.0)
    np.testing.assert_allclose(rot.true_field(0.0), [-10_000.0, 0.0, 0.0], atol=1e-9)
    with pytest.raises(SceneError, match="cross_coupling"):
        CalibrationMismatch(cross_coupling=((0.1, 0, 0), (0, 0, 0), (0, 0, 0)))


def test_outputs_start_off_and_off_means_zero() -> None:
    b = SimulatedCoilBackend(scene=scene_with(CoilResponse()))
    b.command([5.0, 0.0, -5.0], 0.0)
    assert b.status(0.5).output_on is False
    np.testing.assert_array_equal(b.measured_currents(0.5), np.zeros(3))  # off: nothing flows
    b.set_output(True, 0.5)
    assert b.measured_currents(1.0)[0] == pytest.approx(5.0, rel=1e-6)  # the setpoint flows
    b.set_output(False, 1.0)
    assert abs(b.measured_currents(2.0)[0]) < 1e-12  # decays through L/R to 0
    b.set_output(True, 2.0)
    b.close()  # close switches off: nothing flows afterwards (the plant is stopped at 0)
    assert b.closed and not b.output_on


def test_supply_watchdog_switches_off_and_latches() -> None:
    b = backend_with(watchdog_s=0.5)
    b.command([3.0, 0.0, 0.0], 0.0)
    b.command([3.0, 0.0, 0.0], 0.4)
    assert b.measured_currents(0.8)[0] == 3.0 and b.status(0.8).ok
    st = b.status(1.0)  # no command since 0.4 s: tripped at 0.9 s
    assert st.fault is not None and "supply watchdog" in st.fault and st.output_on is False
    np.testing.assert_array_equal(b.measured_currents(1.0), np.zeros(3))
    b.set_output(True, 1.1)
    b.command([3.0, 0.0, 0.0], 1.1)
    assert not b.output_on and not np.any(b.measured_currents(1.2))  # latched until close
    quiet = SimulatedCoilBackend(watchdog_s=0.5)  # outputs off: nothing to trip
    assert quiet.status(10.0).ok


@pytest.mark.parametrize(
    ("bits", "full_scale_a", "worst"),
    [(3, 30.0, "22.5"), (12, 24.0, "20.0039")],  # issue 8: both once passed
)
def test_dac_that_could_exceed_the_limit_is_refused(
    bits: int, full_scale_a: float, worst: str
) -> None:
    scene = scene_with(DacQuantization(bits=bits, full_scale_a=full_scale_a))
    with pytest.raises(BackendError, match=rf"dac_quantization: .*comes out as {worst}"):
        SimulatedCoilBackend(scene=scene, current_limit_a=20.0)
    SimulatedCoilBackend(scene=scene)  # without a limit to check against: built
    ok = DacQuantization(bits=16, full_scale_a=20.0)
    assert ok.max_output_a(20.0) <= 20.0
    SimulatedCoilBackend(scene=scene_with(ok), current_limit_a=20.0)


def test_dac_max_output_is_the_worst_case() -> None:
    rng = np.random.default_rng(3)
    for bits, fs in ((3, 30.0), (12, 24.0), (16, 20.0), (8, 25.5)):
        q = DacQuantization(bits=bits, full_scale_a=fs)
        c = np.concatenate([rng.uniform(-20.0, 20.0, 20_000), [-20.0, 20.0]])
        worst = float(np.max(np.abs(quantize_currents(c, bits=bits, full_scale_a=fs))))
        assert q.max_output_a(20.0) == pytest.approx(worst, abs=1e-12)


def test_noise_that_would_trip_the_monitor_is_refused() -> None:
    noisy = scene_with(CurrentNoise(sigma_a=0.05))
    with pytest.raises(BackendError, match=r"current_noise: sigma_a=0.05 A: 6 sigma"):
        SimulatedCoilBackend(scene=noisy, current_limit_a=20.0, overcurrent_margin_a=0.2)
    SimulatedCoilBackend(scene=noisy, current_limit_a=20.0, overcurrent_margin_a=0.5)
    for name in ("ideal", "noisy_coils", "realistic"):  # the shipped scenes pass
        SimulatedCoilBackend(
            scene=load_scene(name), current_limit_a=20.0, overcurrent_margin_a=0.2
        )


@pytest.mark.parametrize(
    ("effect", "param"),
    [
        (lambda: CoilResponse(resistance_ohm=1e-320), "resistance_ohm"),
        (lambda: CoilResponse(inductance_h=0.0), "inductance_h"),
        (lambda: Thermal(heat_capacity_j_per_k=1e-300), "heat_capacity_j_per_k"),
        (lambda: DacQuantization(full_scale_a=1e-320), "full_scale_a"),
    ],
)
def test_subnormal_or_zero_physical_values_are_refused(effect, param: str) -> None:
    with pytest.raises(SceneError, match=param):
        effect()
