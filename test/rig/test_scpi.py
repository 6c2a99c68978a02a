"""The SCPI backend against the simulated supplies of config/instruments (pyvisa-sim).

Every test gets its own copy of the definitions file: pyvisa-sim keeps one simulated
instrument per library path and process, so a copy is a fresh set of instruments. A
second VISA session on the same library (the ``spy``) looks at the instruments the way
a person at the front panel would.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pyvisa = pytest.importorskip("pyvisa")
pytest.importorskip("pyvisa_sim")

from amscr_ros.config_paths import config_path  # noqa: E402
from amscr_ros.rig import CoilDriver, DriverMode, RigConfig, make_backend  # noqa: E402
from amscr_ros.rig.backends import DIALECTS, ScpiCoilBackend, ScpiSettings  # noqa: E402
from amscr_ros.rig.errors import BackendError, CoilError, InstrumentError  # noqa: E402

ONE = "TCPIP0::coil-supply.sim::inst0::INSTR"
THREE = tuple(f"TCPIP0::coil-{a}.sim::inst0::INSTR" for a in "xyz")
TIMEOUT = "TCPIP0::coil-supply-timeout.sim::inst0::INSTR"
PROTECT = "TCPIP0::coil-supply-protect.sim::inst0::INSTR"
SMALL = "TCPIP0::coil-supply-10a.sim::inst0::INSTR"
VCAP = "TCPIP0::coil-supply-vcap.sim::inst0::INSTR"
LIMIT = 20.0
DT = 0.005


@pytest.fixture
def library(tmp_path: Path) -> str:
    copy = tmp_path / "bench_supply.yaml"
    shutil.copy(config_path("instruments", "bench_supply.yaml"), copy)
    return f"{copy}@sim"


class Spy:
    """A second session on the simulated instruments, recording nothing of the backend."""

    def __init__(self, library: str) -> None:
        self.rm = pyvisa.ResourceManager(library)
        self.sessions: dict[str, Any] = {}

    def session(self, name: str) -> Any:
        if name not in self.sessions:
            self.sessions[name] = self.rm.open_resource(
                name, read_termination="\n", write_termination="\n", timeout=500
            )
        return self.sessions[name]

    def channel(self, name: str, channel: int, query: str) -> str:
        s = self.session(name)
        if name == ONE or name in (TIMEOUT, PROTECT, SMALL, VCAP):
            s.write(f"INST:NSEL {channel}")
        return str(s.query(query)).strip()

    def outputs(self, names: tuple[str, ...]) -> list[tuple[float, int]]:
        """(programmed current A, output 0/1) of x, y, z."""
        if len(names) == 1:
            where = [(names[0], ch) for ch in (1, 2, 3)]
        else:
            where = [(n, 1) for n in names]
        return [
            (float(self.channel(n, ch, "MEAS:CURR?")), int(self.channel(n, ch, "OUTP?")))
            for n, ch in where
        ]


@pytest.fixture
def spy(library: str) -> Iterator[Spy]:
    s = Spy(library)
    yield s
    for session in s.sessions.values():
        session.close()


class Recording:
    """Wraps a PyVISA resource and records every command written to it."""

    def __init__(self, inner: Any, log: list[str]) -> None:
        self._inner, self._log = inner, log

    def write(self, command: str) -> Any:
        self._log.append(command)
        return self._inner.write(command)

    def query(self, command: str) -> Any:
        self._log.append(command)
        return self._inner.query(command)

    def close(self) -> None:
        self._inner.close()


def backend(library: str, *resources: str, **options: Any) -> ScpiCoilBackend:
    return make_backend(  # type: ignore[return-value]
        "scpi",
        config=RigConfig(),
        visa_library=library,
        visa_resources=resources or (ONE,),
        **options,
    )


def driver_on(b: ScpiCoilBackend, **overrides: Any) -> CoilDriver:
    values = {"ramp_tau_s": 0.0, "command_timeout_s": math.inf, **overrides}
    cfg = dataclasses.replace(RigConfig(), **values)
    d = CoilDriver(b, config=cfg)
    d.step(0.0)
    return d


def run(d: CoilDriver, t0: float, t1: float, request: tuple[float, float] | None = None) -> Any:
    state = None
    for t in np.arange(t0, t1 + 0.5 * DT, DT):
        if request is not None:
            d.request_field(*request, float(t))
        state = d.step(float(t))
    return state


# ------------------------------------------------------------------------------ normal use
@pytest.mark.parametrize("resources", [(ONE,), THREE], ids=["one supply", "three supplies"])
def test_currents_set_and_read_back_with_outputs_following_the_driver(
    library: str, spy: Spy, resources: tuple[str, ...]
) -> None:
    b = backend(library, *resources)
    assert b.identities and all(i.startswith("AMSCR-SIM") for i in b.identities)
    d = driver_on(b)
    assert spy.outputs(resources) == [(0.0, 0), (0.0, 0), (0.0, 0)]  # opened off at 0 A
    assert d.enable().ok
    s = run(d, DT, 0.2, request=(30_000.0, math.radians(30.0)))
    expected = RigConfig().calibration.inverse @ np.array([-15_000.0, 25_980.762, 0.0])
    np.testing.assert_allclose(s.commanded_a, expected, atol=1e-3)
    np.testing.assert_allclose(s.measured_a, s.commanded_a, atol=1e-4)  # 7 digits read back
    got = spy.outputs(resources)
    np.testing.assert_allclose([c for c, _ in got], s.commanded_a, atol=1e-4)
    assert [o for _, o in got] == [1, 1, 1] and s.output_on and s.fault is None
    assert d.disable().ok
    s = run(d, s.t + DT, s.t + 0.2)
    assert s.at_zero and not s.output_on
    assert spy.outputs(resources) == [(0.0, 0), (0.0, 0), (0.0, 0)]
    d.shutdown()
    assert b.closed


def test_open_arms_the_watchdog_and_close_leaves_everything_off(library: str, spy: Spy) -> None:
    b = backend(library, supply_watchdog_s=0.4)
    s = spy.session(ONE)
    assert s.query("OUTP:PROT:WDOG?").strip() == "1"
    assert float(s.query("OUTP:PROT:WDOG:DEL?")) == pytest.approx(0.4)
    b.set_output(True, 0.0)
    b.command([5.0, -5.0, 2.0], 0.0)
    b.close()
    b.close()  # twice is fine
    assert spy.outputs((ONE,)) == [(0.0, 0), (0.0, 0), (0.0, 0)]
    assert s.query("OUTP:PROT:WDOG?").strip() == "0"
    with pytest.raises(BackendError, match="closed"):
        b.command(np.zeros(3), 1.0)
    assert not DIALECTS["inst_nsel_no_watchdog"].has_watchdog
    with pytest.raises(BackendError, match="has no output watchdog"):
        ScpiSettings(supply_dialect="inst_nsel_no_watchdog")
    quiet = backend(library, supply_dialect="inst_nsel_no_watchdog", supply_watchdog_s=0.0)
    quiet.close()


def test_the_limits_hold_before_anything_reaches_an_instrument(library: str) -> None:
    b = backend(library)
    log: list[str] = []
    b._instruments = [Recording(i, log) for i in b._instruments]
    d = driver_on(b, ramp_tau_s=0.01)
    d.enable()
    rng = np.random.default_rng(8)
    bad = [math.nan, math.inf, -math.inf, 1e308, -1e-9, 60_000.0]
    t = 0.0
    for k in range(400):
        t += DT
        mag = float(rng.choice(bad)) if k % 3 == 0 else float(rng.uniform(0.0, 50_000.0))
        phi = float(rng.choice([math.nan, math.inf])) if k % 7 == 0 else float(rng.normal(0, 3))
        try:
            d.request_field(mag, phi, t)
        except CoilError:
            pass
        s = d.step(t)
        assert np.all(np.abs(s.commanded_a) <= LIMIT)
    currents = [float(c.split()[1]) for c in log if c.startswith("CURR ")]
    assert len(currents) > 100 and max(abs(c) for c in currents) <= LIMIT
    assert all(math.isfinite(c) for c in currents)
    assert s.fault is None  # no instrument ever refused a value
    with pytest.raises(BackendError, match="exceed current_limit_a"):
        b.command([20.5, 0.0, 0.0], t)  # the backend's own backstop
    d.shutdown()


# ---------------------------------------------------------------------------- fault injection
def assert_latched_off(d: CoilDriver, spy: Spy, resources: tuple[str, ...], why: str) -> Any:
    s = d.step(d._t + DT)  # type: ignore[operator]
    assert s.state is DriverMode.ESTOP and s.fault is not None and why in s.fault, s.fault
    assert s.at_zero and not s.output_on and not d.enable().ok
    return s


def test_an_instrument_error_latches_with_every_output_off(library: str, spy: Spy) -> None:
    b = backend(library)
    d = driver_on(b)
    d.enable()
    s = run(d, DT, 0.1, request=(30_000.0, 0.7))
    assert s.state is DriverMode.ENABLED
    spy.session(ONE).write("SIM:INJECT:ERROR")  # unknown: the supply queues -100
    s = run(d, s.t + DT, s.t + 0.1, request=(30_000.0, 0.7))
    assert s.state is DriverMode.ESTOP
    assert 'reported -100,"Command error"' in s.fault
    assert spy.outputs((ONE,)) == [(0.0, 0), (0.0, 0), (0.0, 0)]
    assert b.status(s.t).fault is not None  # stays until the backend is opened again
    assert d.reset().ok
    assert_latched_off(d, spy, (ONE,), "Command error")
    d.shutdown()
    again = backend(library)  # reopening clears it
    assert again.status(0.0).ok
    again.close()


def test_a_time_out_latches_with_every_output_off(library: str, spy: Spy) -> None:
    b = backend(library, TIMEOUT, visa_timeout_s=0.05)
    d = driver_on(b)
    assert d.step(DT).state is DriverMode.ESTOP  # the first read-back times out
    s = assert_latched_off(d, spy, (TIMEOUT,), "time-out")
    assert "coil x: reading the current: time-out" in s.fault and np.all(np.isnan(s.measured_a))
    # (MEAS:CURR? never answers on this supply, so the spy reads the outputs only)
    assert [int(spy.channel(TIMEOUT, ch, "OUTP?")) for ch in (1, 2, 3)] == [0, 0, 0]
    d.shutdown()


def test_after_a_time_out_the_silent_instrument_is_not_asked_again(library: str) -> None:
    b = backend(library, TIMEOUT, visa_timeout_s=0.05)
    log: list[str] = []
    b._instruments = [Recording(i, log) for i in b._instruments]
    d = driver_on(b)
    d.enable()
    s = d.step(DT)  # the first read-back times out: latched
    assert s.state is DriverMode.ESTOP and "time-out" in s.fault
    assert "OUTP 0" in log  # it was told to switch off all the same
    asked = len(log)
    for k in range(2, 400):  # 2 s of steps (the e-stop service waits for each of them)
        s = d.step(k * DT)
        assert np.all(np.isnan(s.measured_a))  # never a stale value
    assert len(log) == asked, log[asked:]  # not one more ask of the silent supply
    d.shutdown()


def test_after_a_fault_the_instruments_that_answer_are_polled_slowly(library: str) -> None:
    b = backend(library, *THREE)
    log: list[str] = []
    b._instruments = [Recording(i, log) for i in b._instruments]
    d = driver_on(b)
    d.enable()
    s = run(d, DT, 0.05, request=(30_000.0, 0.7))
    b._instruments[1].close()  # coil y's link goes away
    s = run(d, s.t + DT, s.t + 0.05, request=(30_000.0, 0.7))
    assert s.state is DriverMode.ESTOP and "lost connection" in s.fault
    log.clear()
    s = run(d, s.t + DT, s.t + 2.0)  # 2 s at 200 Hz
    reads = log.count("MEAS:CURR?")
    assert 2 <= reads <= 2 * 3  # x and z, about once a second: not 2 x 400
    assert math.isnan(s.measured_a[1]) and s.measured_a[0] == 0.0 and s.measured_a[2] == 0.0
    d.shutdown()


def test_a_lost_connection_latches_and_switches_the_others_off(library: str, spy: Spy) -> None:
    b = backend(library, *THREE)
    d = driver_on(b)
    d.enable()
    s = run(d, DT, 0.1, request=(30_000.0, 0.7))
    assert [o for _, o in spy.outputs(THREE)] == [1, 1, 1]
    b._instruments[1].close()  # coil y's link goes away under the backend
    s = run(d, s.t + DT, s.t + 0.05, request=(30_000.0, 0.7))
    assert s.state is DriverMode.ESTOP and "lost connection" in s.fault, s.fault
    got = spy.outputs(THREE)
    assert got[0] == (0.0, 0) and got[2] == (0.0, 0)  # x and z still answer: off at 0 A
    assert math.isnan(s.measured_a[1])  # y is not measured any more: no stale value
    d.shutdown()


def test_an_output_that_does_not_switch_on_is_a_fault(library: str, spy: Spy) -> None:
    b = backend(library, PROTECT)
    d = driver_on(b)
    d.enable()
    s = d.step(DT)
    assert s.state is DriverMode.ESTOP
    assert "output on: refused: the output stayed off" in s.fault and "-221" in s.fault
    d.shutdown()


def test_an_output_the_supply_switches_off_by_itself_is_a_fault(library: str, spy: Spy) -> None:
    b = backend(library)
    d = driver_on(b)
    d.enable()
    s = run(d, DT, 0.1, request=(30_000.0, 0.7))
    assert s.state is DriverMode.ENABLED and [o for _, o in spy.outputs((ONE,))] == [1, 1, 1]
    front = spy.session(ONE)  # an interlock opens coil y's output (the setpoint stays)
    front.write("INST:NSEL 2")
    front.write("OUTP 0")
    front.write(f"INST:NSEL {b._selected[0]}")  # leave the selection as the backend has it
    s = run(d, s.t + DT, s.t + 0.05, request=(30_000.0, 0.7))
    assert s.state is DriverMode.ESTOP, s.fault
    assert "coil y: output off while enabled" in s.fault and "switched it off" in s.fault
    assert spy.outputs((ONE,)) == [(0.0, 0), (0.0, 0), (0.0, 0)]
    d.shutdown()


class Limited(Recording):
    """A supply that delivers at most ``cap`` A whatever it is told (its voltage limit)."""

    cap = 5.0

    def query(self, command: str) -> Any:
        reply = super().query(command)
        if command == "MEAS:CURR?":
            return f"{max(-self.cap, min(self.cap, float(reply))):+.6E}"
        return reply


def test_a_supply_that_delivers_less_than_commanded_latches_once_settled(library: str) -> None:
    b = backend(library)
    assert b.measurement_lag_s == pytest.approx(0.02 + 0.005)  # poll + update periods
    b._instruments = [Limited(i, []) for i in b._instruments]
    d = driver_on(b)
    d.enable()
    settle = RigConfig().tracking_settle_s + b.measurement_lag_s
    s = run(d, DT, settle - DT, request=(30_000.0, 0.0))  # 12 A asked of coil y
    assert s.state is DriverMode.ENABLED  # still within the settling allowance
    s = run(d, settle, settle + 0.01, request=(30_000.0, 0.0))
    assert s.state is DriverMode.ESTOP
    assert s.fault == "coil y: measured 5 A, commanded 12 A (supply output off or limited?)"
    d.shutdown()


# ------------------------------------------------------------------------------ refused at open
def test_a_supply_that_cannot_reach_the_limit_is_refused(library: str, spy: Spy) -> None:
    with pytest.raises(BackendError, match=r"-10.2 to 10.2 A, which does not cover .* \+-20 A"):
        backend(library, SMALL)
    assert spy.outputs((SMALL,)) == [(0.0, 0), (0.0, 0), (0.0, 0)]  # left off
    with pytest.raises(BackendError, match="supply_compliance_v=60 V is above"):
        backend(library, supply_compliance_v=60.0)


def test_the_compliance_defaults_to_r_times_the_limit_and_is_read_back(
    library: str, spy: Spy
) -> None:
    b = backend(library)  # rig.yaml: 2 ohm x 20 A
    assert b.compliance_v == pytest.approx(40.0)
    assert [float(spy.channel(ONE, ch, "VOLT?")) for ch in (1, 2, 3)] == [40.0] * 3
    b.close()
    rig = dataclasses.replace(RigConfig(), current_limit_a=15.0, working_field_a_per_m=20_000.0)
    b = make_backend("scpi", config=rig, visa_library=library)
    assert b.compliance_v == pytest.approx(30.0)  # follows a lowered limit
    b.close()
    b = backend(library, supply_compliance_v=24.0)  # given: taken as is
    assert float(spy.channel(ONE, 1, "VOLT?")) == 24.0
    b.close()
    hot = dataclasses.replace(RigConfig(), coil_resistance_ohm=2.5)  # 50 V > VOLT? MAX 40 V
    with pytest.raises(BackendError, match=r"supply_compliance_v=50 V \(R x I_max"):
        make_backend("scpi", config=hot, visa_library=library)
    with pytest.raises(BackendError, match="needs the coils' resistance"):
        ScpiCoilBackend(ScpiSettings(visa_library=library), current_limit_a=20.0)


def test_a_compliance_that_does_not_read_back_refuses_to_open(library: str, spy: Spy) -> None:
    with pytest.raises(InstrumentError, match="compliance set to 40 V reads back as 10 V"):
        backend(library, VCAP)
    assert [int(spy.channel(VCAP, ch, "OUTP?")) for ch in (1, 2, 3)] == [0, 0, 0]


def test_unknown_resources_and_libraries_are_one_line_errors(library: str, tmp_path: Path) -> None:
    with pytest.raises(InstrumentError, match="did not identify itself"):
        backend(library, "TCPIP0::nowhere.sim::inst0::INSTR")
    with pytest.raises(InstrumentError, match="cannot load the VISA library"):
        backend(f"{tmp_path / 'missing.yaml'}@sim")


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"visa_resources": (ONE, THREE[0])}, "one three-channel supply or three supplies"),
        ({"visa_resources": (ONE, ONE, ONE)}, "must be distinct"),
        ({"supply_dialect": "rigol"}, "unknown; known dialects: inst_nsel"),
        ({"visa_timeout_s": 0.0}, r"visa_timeout_s must be in \[0.01, 10\] s"),
        ({"supply_watchdog_s": 0.01}, r"supply_watchdog_s must be 0 or in \[0.05, 60\]"),
        ({"supply_poll_period_s": 0.3}, "below half the watchdog"),
        ({"supply_compliance_v": math.nan}, "supply_compliance_v must be a finite number"),
        ({"supply_compliance_v": 0.05}, r"must be 0 \(R x I_max\) or in \[0.1, 1000\] V"),
    ],
)
def test_invalid_settings(options: dict[str, Any], match: str) -> None:
    with pytest.raises(BackendError, match=match):
        ScpiSettings(**options)


def test_unknown_option_names_the_known_ones() -> None:
    with pytest.raises(BackendError, match="unknown option 'visa_resource'; known options: visa"):
        make_backend("scpi", config=RigConfig(), visa_resource=ONE)


def test_the_step_rate_must_feed_the_supply_watchdog() -> None:
    from amscr_ros.rig.backends.scpi import step_rate_problem

    why = step_rate_problem(3.0, 0.5)
    assert why is not None and "rate_hz=3 Hz" in why and "supply_watchdog_s=0.5 s" in why
    assert "at least 4 Hz" in why and "\n" not in why
    assert step_rate_problem(4.0, 0.5) is None  # 2 x 0.25 s = 0.5 s
    assert step_rate_problem(1.0, 0.0) is None  # not armed
