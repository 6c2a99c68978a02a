"""coil_driver as its own process: every way it can stop leaves the field off.

- SIGINT and SIGTERM: the driver ramps to 0 A, *publishes* the zero state, exits 0
  (issue 8: it used to log "0 A" and never publish it; its last message said 8.48 A);
- a lifecycle shutdown: the same, and the process ends by itself;
- SIGKILL: nothing can run in the driver, so the simulated rig's model of the supplies'
  watchdog takes the field to zero (rig_sim in this process: its postures show it).
"""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import CoilCurrents, FieldRequest, Posture  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.bringup import NodeSpec  # noqa: E402
from amscr_ros.config_paths import config_path  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.rig_sim import RigSimNode  # noqa: E402
from amscr_ros.rig import in_plane_field, load_rig_config  # noqa: E402

pytestmark = pytest.mark.ros

FIELD = 30_000.0
PHI = math.radians(40.0)
ON = load_rig_config().calibration.inverse @ in_plane_field(FIELD, PHI)
START_S = 60.0  # a node process starting on a loaded machine (imports, DDS discovery)


def driver_process(start_node, **overrides: object):
    return start_node(
        NodeSpec(
            "coil_driver",
            params_file=config_path("nodes", "coil_driver.yaml"),
            overrides={"ramp_tau_s": 0.0, "command_timeout_s": math.inf, **overrides},
        )
    )


GOALS = {
    Transition.TRANSITION_CONFIGURE: "inactive",
    Transition.TRANSITION_ACTIVATE: "active",
    Transition.TRANSITION_ACTIVE_SHUTDOWN: "finalized",
}


def change_state(graph, transition: int, timeout: float = START_S) -> bool:
    """``coil_driver/change_state`` from this process; True once in the goal state.

    A first call right after discovery can lose its answer (the server has not seen the
    client's reply reader yet); then the state says whether it happened, else it is
    asked again.
    """
    probe = graph.probe.node
    client = probe.create_client(ChangeState, "/coil_driver/change_state")
    states = probe.create_client(GetState, "/coil_driver/get_state")
    deadline = time.monotonic() + timeout
    while True:
        graph.wait_for(client.service_is_ready, timeout, what="coil_driver/change_state")
        req = ChangeState.Request()
        req.transition.id = transition
        future = client.call_async(req)
        try:
            return bool(
                graph.wait_for(future.done, 5.0, what="the answer") and future.result().success
            )
        except pytest.fail.Exception:
            pass
        if transition == Transition.TRANSITION_ACTIVE_SHUTDOWN:
            return True  # the node may be gone already: the caller checks the exit
        asked = states.call_async(GetState.Request())
        try:
            graph.wait_for(asked.done, 5.0, what="the state")
            if asked.result().current_state.label == GOALS[transition]:
                return True
        except pytest.fail.Exception:
            pass
        if time.monotonic() > deadline:
            pytest.fail(f"coil_driver never answered transition {transition}")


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


def bring_up(graph, proc) -> None:
    """Listen, configure, activate, request the field and wait until it flows."""
    probe = graph.probe
    probe.listen(CoilCurrents, topics.COIL_CURRENTS, common.RELIABLE_QOS)
    pub = probe.node.create_publisher(FieldRequest, topics.FIELD_REQUEST, common.RELIABLE_QOS)
    graph.pub = pub
    graph.start()
    assert change_state(graph, Transition.TRANSITION_CONFIGURE), proc.output()
    assert change_state(graph, Transition.TRANSITION_ACTIVATE), proc.output()
    graph.wait_for(lambda: pub.get_subscription_count() >= 1, timeout=START_S, what="driver")

    def flowing() -> CoilCurrents | None:
        pub.publish(convert.field_request(FIELD, PHI, probe.node.get_clock().now().to_msg()))
        msg = probe.last(topics.COIL_CURRENTS)
        ok = msg is not None and np.allclose(msg.measured_a, ON, atol=1e-9)
        return msg if ok else None

    graph.wait_for(flowing, timeout=START_S, what="the field's currents")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_ramps_to_zero_and_publishes_it_before_exiting(
    graph, start_node, sig: int
) -> None:
    proc = driver_process(start_node)
    bring_up(graph, proc)
    graph.probe.clear(topics.COIL_CURRENTS)
    proc.signal(sig)
    assert proc.wait_exit(timeout_s=30.0) == 0, proc.output()
    last = wait_zero_state(graph)  # published before the exit (issue 8: it never was)
    msgs = graph.probe.got(topics.COIL_CURRENTS)
    assert not any(last.measured_a) and not last.fault
    peak = [float(np.max(np.abs(m.commanded_a))) for m in msgs]
    assert any(0.0 < p < float(np.max(np.abs(ON))) for p in peak), peak  # ramped, not cut
    out = proc.output()
    assert "Failed to publish" not in out and "Traceback" not in out, out


def test_a_lifecycle_shutdown_ramps_to_zero_and_ends_the_process(graph, start_node) -> None:
    proc = driver_process(start_node)
    bring_up(graph, proc)
    assert change_state(graph, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert proc.wait_exit(timeout_s=30.0) == 0, proc.output()
    wait_zero_state(graph)


def test_after_sigkill_the_supplies_watchdog_takes_the_field_to_zero(graph, start_node) -> None:
    graph.add(
        RigSimNode(
            context=graph.context,
            parameter_overrides=[
                Parameter("driver_timeout_s", value=0.5),
                Parameter("plant_rate_hz", value=100.0),
            ],
        )
    )
    graph.probe.listen(Posture, topics.TRUE_POSTURE, common.RELIABLE_QOS)
    proc = driver_process(start_node)
    bring_up(graph, proc)

    def posture_at(magnitude: float) -> Posture | None:
        p = graph.probe.last(topics.TRUE_POSTURE)
        ok = p is not None and p.field_magnitude_a_per_m == pytest.approx(magnitude, abs=1.0)
        return p if ok else None

    bent = graph.wait_for(lambda: posture_at(FIELD), timeout=START_S, what="the robot bent")
    assert abs(bent.tip_angle_rad) > 0.3
    proc.signal(signal.SIGKILL)
    assert proc.wait_exit(timeout_s=30.0) == -signal.SIGKILL
    last_currents = graph.probe.last(topics.COIL_CURRENTS)
    assert np.allclose(last_currents.measured_a, ON)  # the driver's last word: the field on
    straight = graph.wait_for(lambda: posture_at(0.0), what="the field off after the kill")
    assert abs(straight.tip_angle_rad) < abs(bent.tip_angle_rad)
