"""coil_driver node, in-process.

A managed node: nothing flows before activate; deactivate, cleanup and shutdown ramp to
0 A. Currents K^-1 H, the 20 A limit under any input, saturation, e-stop, watchdog,
diagnostics, parameters.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import CoilCurrents, FieldRequest, FieldState  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.config_paths import config_path  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.coil_driver import CoilDriverNode  # noqa: E402
from amscr_ros.rig.coils import in_plane_field, load_rig_config  # noqa: E402

pytestmark = pytest.mark.ros

LIMIT_A = 20.0
SETTLED_A = 1e-6  # currents after the ramp (tau 2 ms, ideal backend), A
FIELD = 30_000.0
K_INV = load_rig_config().calibration.inverse


def params(**values: object) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def start_driver(graph, *, activate: bool = True, **overrides: object) -> CoilDriverNode:
    """A driver node in the graph; configured and activated unless ``activate`` is False."""
    values = {"ramp_tau_s": 0.002, "command_timeout_s": 10.0, **overrides}
    node = graph.add(CoilDriverNode(context=graph.context, parameter_overrides=params(**values)))
    probe = graph.probe
    probe.listen(CoilCurrents, topics.COIL_CURRENTS, common.RELIABLE_QOS)
    probe.listen(FieldState, topics.FIELD_APPLIED, common.RELIABLE_QOS)
    probe.listen(DiagnosticArray, topics.DIAGNOSTICS, common.RELIABLE_QOS)
    graph.request_pub = probe.node.create_publisher(
        FieldRequest, topics.FIELD_REQUEST, common.RELIABLE_QOS
    )
    graph.start()
    graph.wait_matched(graph.request_pub)
    if activate:
        assert change_state(graph, node, Transition.TRANSITION_CONFIGURE)
        assert change_state(graph, node, Transition.TRANSITION_ACTIVATE)
        graph.wait_for(lambda: probe.last(topics.COIL_CURRENTS), what="first CoilCurrents")
    return node


def change_state(graph, node: CoilDriverNode, transition: int) -> bool:
    """Ask for a lifecycle transition through ``coil_driver/change_state``."""
    client = graph.probe.node.create_client(ChangeState, f"/{node.get_name()}/change_state")
    req = ChangeState.Request()
    req.transition.id = transition
    return bool(graph.call(client, req).success)


def wait_zero_state(graph) -> CoilCurrents:
    """Wait until the last CoilCurrents says 0 A commanded, disabled.

    The answer of a lifecycle transition can overtake the last messages published
    during it, and a process's last messages arrive after it has exited.
    """
    return graph.wait_for(
        lambda: (
            (m := graph.probe.last(topics.COIL_CURRENTS))
            and not any(m.commanded_a)
            and m.state == CoilCurrents.STATE_DISABLED
            and m
        ),
        what="the zero state",
    )


def lifecycle_state(graph, node: CoilDriverNode) -> str:
    client = graph.probe.node.create_client(GetState, f"/{node.get_name()}/get_state")
    return str(graph.call(client, GetState.Request()).current_state.label)


def request(graph, magnitude: float, direction_rad: float) -> None:
    stamp = graph.probe.node.get_clock().now().to_msg()
    graph.request_pub.publish(convert.field_request(magnitude, direction_rad, stamp))


def wait_currents(
    graph, expected: np.ndarray, tol: float = SETTLED_A, what: str = "currents"
) -> CoilCurrents:
    def settled():
        msg = graph.probe.last(topics.COIL_CURRENTS)
        ok = msg is not None and np.allclose(msg.measured_a, expected, atol=tol, rtol=0.0)
        return msg if ok else None

    return graph.wait_for(settled, what=f"{what} {np.round(expected, 4).tolist()} A")


def trigger(graph, node: CoilDriverNode, name: str) -> Trigger.Response:
    client = graph.probe.node.create_client(Trigger, f"/{node.get_name()}/{name}")
    return graph.call(client, Trigger.Request())


def test_currents_equal_k_inverse_h(graph) -> None:
    node = start_driver(graph)
    assert node.driver.state.value == "enabled"  # activated
    for deg in (0.0, 60.0, -135.0, 400.0):
        phi = math.radians(deg)
        expected = K_INV @ in_plane_field(FIELD, phi)
        request(graph, FIELD, phi)
        msg = wait_currents(graph, expected)
        np.testing.assert_allclose(msg.commanded_a, expected, atol=SETTLED_A)
        np.testing.assert_allclose(msg.requested_a, expected, atol=1e-12)
        assert (
            msg.state == CoilCurrents.STATE_ENABLED
            and not msg.saturated
            and msg.saturation_scale == 1.0
        )
        # unwrapped near the request: 400 deg stays 400 deg (a wrapped 40 deg would never match)
        applied = graph.wait_for(
            lambda phi=phi: (
                (m := graph.probe.last(topics.FIELD_APPLIED))
                and abs(m.direction_rad - phi) < 1e-6
                and m
            ),
            what=f"applied field at {deg} deg",
        )
        assert applied.magnitude_a_per_m == pytest.approx(FIELD, abs=1e-2)
        np.testing.assert_allclose(
            [applied.field_a_per_m.x, applied.field_a_per_m.y, applied.field_a_per_m.z],
            in_plane_field(FIELD, phi),
            atol=1e-2,
        )


def test_no_input_commands_more_than_the_limit(graph) -> None:
    node = start_driver(graph)
    good = K_INV @ in_plane_field(FIELD, math.radians(45.0))
    request(graph, FIELD, math.radians(45.0))
    wait_currents(graph, good)
    bad = [
        (math.nan, 0.0),
        (math.inf, 0.0),
        (-math.inf, 0.0),
        (1e12, 0.3),
        (-FIELD, 0.0),
        (-1e-9, 0.0),
        (60_000.0, 0.0),
        (FIELD, math.nan),
        (FIELD, math.inf),
        (1e308, -math.inf),
        (math.nan, math.nan),
    ]
    # one at a time: a burst could overflow the queue (depth 10)
    for i, (mag, phi) in enumerate(bad):
        request(graph, mag, phi)
        graph.wait_for(
            lambda i=i: node.diagnostics.dropped_count("field requests (rejected)") == i + 1,
            what=f"rejection of ({mag}, {phi})",
        )
    request(graph, 50_000.0, 0.0)  # the largest valid request: exactly 20 A on one coil
    wait_currents(graph, K_INV @ in_plane_field(50_000.0, 0.0))
    msgs = graph.probe.got(topics.COIL_CURRENTS)
    commanded = np.array([m.commanded_a for m in msgs])
    measured = np.array([m.measured_a for m in msgs])
    assert np.all(np.isfinite(commanded)) and np.all(np.isfinite(measured))
    assert np.max(np.abs(commanded)) <= LIMIT_A and np.max(np.abs(measured)) <= LIMIT_A
    # between the good request and the last one nothing else was ever targeted
    targets = {tuple(np.round(m.requested_a, 9)) for m in msgs}
    allowed = {
        tuple(np.round(v, 9)) for v in (np.zeros(3), good, K_INV @ in_plane_field(50_000.0, 0.0))
    }
    assert targets <= allowed


def test_saturated_request_is_scaled_as_a_vector(graph, tmp_path: Path) -> None:
    rig = tmp_path / "rig.yaml"
    rig.write_text("max_field_a_per_m: 80000.0\n")
    start_driver(graph, rig_config=str(rig))
    phi = math.radians(30.0)
    need = K_INV @ in_plane_field(80_000.0, phi)  # (-16, 27.7, 0) A
    scale = LIMIT_A / np.max(np.abs(need))
    request(graph, 80_000.0, phi)
    msg = wait_currents(graph, need * scale)
    assert msg.saturated and msg.saturation_scale == pytest.approx(scale, rel=1e-12)
    assert np.max(np.abs(msg.commanded_a)) == pytest.approx(LIMIT_A, abs=SETTLED_A)
    assert np.max(np.abs(msg.commanded_a)) <= LIMIT_A
    hx, hy = 2500.0 * np.asarray(msg.commanded_a[:2])
    assert math.atan2(-hx, hy) == pytest.approx(phi, abs=1e-6)  # direction kept
    applied = graph.probe.last(topics.FIELD_APPLIED)
    assert applied.direction_rad == pytest.approx(phi, abs=1e-6)
    assert applied.magnitude_a_per_m == pytest.approx(80_000.0 * scale, rel=1e-6)
    diag = graph.wait_for(
        lambda: (
            (d := graph.probe.last(topics.DIAGNOSTICS))
            and d.status[0].level == DiagnosticStatus.WARN
            and d
        ),
        what="WARN diagnostics",
    )
    assert "saturated" in diag.status[0].message


def test_emergency_stop_latches_until_reset_and_enable(graph) -> None:
    node = start_driver(graph)
    on = K_INV @ in_plane_field(FIELD, 0.5)
    request(graph, FIELD, 0.5)
    wait_currents(graph, on)
    resp = trigger(graph, node, "emergency_stop")
    assert resp.success and "emergency stop" in resp.message
    assert np.all(node.driver.commanded_a == 0.0)  # zero at once, before the next step
    graph.probe.clear(topics.COIL_CURRENTS)
    graph.wait_for(
        lambda: len(graph.probe.got(topics.COIL_CURRENTS)) >= 5, what="CoilCurrents after e-stop"
    )
    request(graph, FIELD, 1.0)  # ignored while latched
    resp = trigger(graph, node, "enable")
    assert not resp.success and "reset" in resp.message
    graph.wait_for(
        lambda: len(graph.probe.got(topics.COIL_CURRENTS)) >= 20, what="more CoilCurrents"
    )
    msgs = graph.probe.got(topics.COIL_CURRENTS)
    assert all(m.state == CoilCurrents.STATE_ESTOP for m in msgs)
    assert max(np.max(np.abs(m.commanded_a)) for m in msgs) == 0.0
    diag = graph.wait_for(
        lambda: (
            (d := graph.probe.last(topics.DIAGNOSTICS))
            and d.status[0].level == DiagnosticStatus.ERROR
            and d
        ),
        what="ERROR diagnostics",
    )
    assert "emergency stop" in diag.status[0].message
    assert trigger(graph, node, "reset").success
    assert node.driver.state.value == "disabled"
    request(graph, FIELD, 1.0)
    assert trigger(graph, node, "enable").success
    request(graph, FIELD, 1.0)
    wait_currents(graph, K_INV @ in_plane_field(FIELD, 1.0))
    assert trigger(graph, node, "disable").success
    wait_currents(graph, np.zeros(3), tol=0.0, what="zero after disable")
    graph.wait_for(
        lambda: (m := graph.probe.last(topics.COIL_CURRENTS)) and not any(m.commanded_a),
        what="0 A commanded after disable",
    )
    assert not node.driver.output_on


def test_watchdog_ramps_to_zero_when_requests_stop(graph) -> None:
    start_driver(graph, command_timeout_s=0.25, ramp_tau_s=0.01)
    request(graph, FIELD, -1.0)
    wait_currents(graph, K_INV @ in_plane_field(FIELD, -1.0), tol=0.1)  # ~45 ms after the request
    msg = graph.wait_for(
        lambda: (m := graph.probe.last(topics.COIL_CURRENTS)) and m.watchdog_tripped and m,
        what="watchdog",
    )
    assert msg.state == CoilCurrents.STATE_ENABLED
    wait_currents(graph, np.zeros(3), tol=1e-4, what="ramp to zero")
    # a ramp, not a jump: intermediate values were published
    mags = [
        np.max(np.abs(m.commanded_a))
        for m in graph.probe.got(topics.COIL_CURRENTS)
        if m.watchdog_tripped
    ]
    assert any(1e-3 < v < 10.0 for v in mags)


def test_diagnostics_and_parameters(graph) -> None:
    node = start_driver(graph)
    diag = graph.wait_for(
        lambda: graph.probe.last(topics.DIAGNOSTICS), timeout=3.0, what="diagnostics"
    )
    st = diag.status[0]
    assert (
        st.name == "coil_driver: coils"
        and st.level == DiagnosticStatus.OK
        and st.hardware_id == "simulated (scene ideal)"
    )
    keys = {kv.key: kv.value for kv in st.values}
    for key in (
        "state",
        "lifecycle",
        "saturated",
        "watchdog_tripped",
        "temperature",
        "fault",
        "power",
        "output_on",
        "coils/currents achieved (Hz)",
        "coils/currents configured (Hz)",
    ):
        assert key in keys
    assert keys["state"] == "enabled" and keys["lifecycle"] == "active"
    # run-time parameters are applied; structural ones are read-only; ranges are enforced
    assert node.set_parameters(params(rate_hz=100.0, ramp_tau_s=0.02))[0].successful
    assert node._step_timer.timer_period_ns == 10_000_000 and node.driver.config.ramp_tau_s == 0.02
    assert not node.set_parameters(params(current_limit_a=30.0))[0].successful
    assert not node.set_parameters(params(scene="noisy_coils"))[0].successful
    assert not node.set_parameters(params(rate_hz=-5.0))[0].successful
    driver = node.driver
    node.close()
    assert np.all(driver.commanded_a == 0.0) and driver.backend.closed and not driver.output_on
    assert node.driver is None
    node.close()  # twice is fine


def test_config_file_declares_only_known_parameters(graph) -> None:
    path = config_path("nodes", "coil_driver.yaml")
    values = parameter_dict_from_yaml_file(str(path), target_nodes=["coil_driver"])
    overrides = [Parameter.from_parameter_msg(msg) for msg in values.values()]
    node = graph.add(CoilDriverNode(context=graph.context, parameter_overrides=overrides))
    unknown = [name for name in values if not node.has_parameter(name)]
    assert not unknown
    assert node.get_parameter("current_limit_a").value == LIMIT_A
    assert node.describe_parameter("backend").read_only
    assert node.driver is None  # the shipped file does not switch anything on


def test_no_current_flows_before_activate(graph) -> None:
    node = start_driver(graph, activate=False)
    assert lifecycle_state(graph, node) == "unconfigured" and node.driver is None
    request(graph, FIELD, 0.3)  # unconfigured: dropped, nothing published
    graph.wait_for(
        lambda: node.diagnostics.dropped_count("field requests (not configured)") == 1,
        what="the request dropped",
    )
    assert graph.probe.got(topics.COIL_CURRENTS) == []
    assert change_state(graph, node, Transition.TRANSITION_CONFIGURE)
    assert lifecycle_state(graph, node) == "inactive"
    backend = node.driver.backend
    assert not backend.output_on
    request(graph, FIELD, 0.3)  # inactive: accepted but not driven
    graph.wait_for(lambda: len(graph.probe.got(topics.COIL_CURRENTS)) >= 20, what="currents")
    msgs = graph.probe.got(topics.COIL_CURRENTS)
    assert all(m.state == CoilCurrents.STATE_DISABLED for m in msgs)
    assert all(not any(m.commanded_a) and not any(m.measured_a) for m in msgs)
    assert not np.any(backend.actual_currents(node.driver._t)) and not backend.output_on
    resp = trigger(graph, node, "enable")
    assert not resp.success and "activate it first" in resp.message
    assert change_state(graph, node, Transition.TRANSITION_ACTIVATE)
    assert backend.output_on
    request(graph, FIELD, 0.3)
    wait_currents(graph, K_INV @ in_plane_field(FIELD, 0.3))


def test_deactivate_cleanup_and_shutdown_ramp_to_zero(graph) -> None:
    node = start_driver(graph, ramp_tau_s=0.0)
    on = K_INV @ in_plane_field(FIELD, 0.8)
    request(graph, FIELD, 0.8)
    wait_currents(graph, on)
    graph.probe.clear(topics.COIL_CURRENTS)
    assert change_state(graph, node, Transition.TRANSITION_DEACTIVATE)
    wait_zero_state(graph)
    mags = [float(np.max(np.abs(m.commanded_a))) for m in graph.probe.got(topics.COIL_CURRENTS)]
    assert any(0.0 < v < np.max(np.abs(on)) for v in mags)  # a ramp, not a jump
    assert not node.driver.output_on and lifecycle_state(graph, node) == "inactive"
    assert change_state(graph, node, Transition.TRANSITION_CLEANUP)
    assert node.driver is None and lifecycle_state(graph, node) == "unconfigured"
    assert change_state(graph, node, Transition.TRANSITION_CONFIGURE)
    assert change_state(graph, node, Transition.TRANSITION_ACTIVATE)
    request(graph, FIELD, 0.8)
    wait_currents(graph, on)
    backend = node.driver.backend
    graph.probe.clear(topics.COIL_CURRENTS)
    assert change_state(graph, node, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    wait_zero_state(graph)
    assert backend.closed and not backend.output_on and node.driver is None
    assert lifecycle_state(graph, node) == "finalized"


def test_a_backend_that_cannot_open_fails_configure(graph) -> None:
    node = start_driver(
        graph,
        activate=False,
        backend="scpi",
        visa_resources=["TCPIP0::coil-supply-10a.sim::inst0::INSTR"],
    )
    assert not change_state(graph, node, Transition.TRANSITION_CONFIGURE)
    assert lifecycle_state(graph, node) == "unconfigured" and node.driver is None


def test_a_step_rate_too_slow_for_the_supply_watchdog_is_refused(graph) -> None:
    # supply_watchdog_s 0.5 s: 2 x the step period must not exceed it (4 Hz at least)
    node = start_driver(graph, activate=False, backend="scpi", rate_hz=3.0)
    assert not change_state(graph, node, Transition.TRANSITION_CONFIGURE)
    assert lifecycle_state(graph, node) == "unconfigured" and node.driver is None
    assert node.set_parameters(params(rate_hz=200.0))[0].successful
    assert change_state(graph, node, Transition.TRANSITION_CONFIGURE)
    result = node.set_parameters(params(rate_hz=3.0))[0]
    assert not result.successful
    assert "rate_hz=3 Hz" in result.reason and "supply_watchdog_s=0.5 s" in result.reason
    assert node.get_parameter("rate_hz").value == 200.0
    assert node.set_parameters(params(rate_hz=4.0))[0].successful  # exactly 2 x 0.25 s
    node.close()


def test_a_current_limit_below_what_the_rig_needs_names_current_limit_a(graph) -> None:
    from amscr_ros.params import ParameterError

    with pytest.raises(ParameterError) as err:
        CoilDriverNode(context=graph.context, parameter_overrides=params(current_limit_a=5.0))
    assert str(err.value) == (
        "parameter current_limit_a=5 A is below the smallest this rig accepts, 12 A: the "
        "working field 30000 A/m (working_field_a_per_m of the rig config) needs 12 A in some "
        "in-plane direction"
    )
    assert "overcurrent_margin_a" not in str(err.value)
    node = graph.add(
        CoilDriverNode(context=graph.context, parameter_overrides=params(current_limit_a=12.0))
    )
    assert node.config.current_limit_a == 12.0  # exactly what the working field needs


@pytest.fixture
def supplies(tmp_path: Path) -> str:
    """A private copy of the simulated supplies (pyvisa-sim: one instrument set per file)."""
    import shutil

    pytest.importorskip("pyvisa_sim")
    copy = tmp_path / "bench_supply.yaml"
    shutil.copy(config_path("instruments", "bench_supply.yaml"), copy)
    return f"{copy}@sim"


def test_the_scpi_backend_drives_current_through_configure_and_activate(graph, supplies) -> None:
    node = start_driver(graph, activate=False, backend="scpi", visa_library=supplies)
    assert change_state(graph, node, Transition.TRANSITION_CONFIGURE)
    assert node.driver.backend.name == "scpi" and not node.driver.output_on
    assert change_state(graph, node, Transition.TRANSITION_ACTIVATE)
    expected = K_INV @ in_plane_field(FIELD, 0.3)
    request(graph, FIELD, 0.3)
    msg = wait_currents(graph, expected, tol=1e-4, what="scpi read-back")  # 7 digits
    assert msg.state == CoilCurrents.STATE_ENABLED and not msg.fault and node.driver.output_on
    assert change_state(graph, node, Transition.TRANSITION_DEACTIVATE)
    wait_zero_state(graph)
    node.close()


def test_an_injected_scpi_fault_shows_in_diagnostics_and_latches(graph, supplies) -> None:
    import pyvisa

    node = start_driver(graph, backend="scpi", visa_library=supplies)
    request(graph, FIELD, 0.3)
    wait_currents(graph, K_INV @ in_plane_field(FIELD, 0.3), tol=1e-4, what="scpi read-back")
    front = pyvisa.ResourceManager(supplies).open_resource(
        "TCPIP0::coil-supply.sim::inst0::INSTR", read_termination="\n", write_termination="\n"
    )
    front.write("SIM:INJECT:ERROR")  # unknown to the supply: it queues -100
    front.close()
    latched = graph.wait_for(
        lambda: (
            (m := graph.probe.last(topics.COIL_CURRENTS))
            and m.state == CoilCurrents.STATE_ESTOP
            and m
        ),
        what="the e-stop",
    )
    assert "Command error" in latched.fault and not any(latched.commanded_a)

    def error_status():
        diag = graph.probe.last(topics.DIAGNOSTICS)
        st = diag.status[0] if diag is not None and diag.status else None
        error = st is not None and st.level == DiagnosticStatus.ERROR
        return st if error and "Command error" in st.message else None

    st = graph.wait_for(error_status, timeout=5.0, what="diagnostics at ERROR")
    assert {kv.key: kv.value for kv in st.values}["state"] == "estop"
    assert not trigger(graph, node, "enable").success  # latched
    graph.probe.clear(topics.COIL_CURRENTS)
    request(graph, FIELD, 0.3)
    graph.wait_for(lambda: len(graph.probe.got(topics.COIL_CURRENTS)) >= 10, what="currents")
    msgs = graph.probe.got(topics.COIL_CURRENTS)
    assert all(m.state == CoilCurrents.STATE_ESTOP and not any(m.commanded_a) for m in msgs)
    node.close()
