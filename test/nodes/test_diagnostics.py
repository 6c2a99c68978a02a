"""Node diagnostics (common.Diagnostics) and the bring-up's rate warnings (issue 7, item 6)."""

from __future__ import annotations

import math
import os

import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import FieldState  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.nodes import common, convert  # noqa: E402
from amscr_ros.nodes.monitor import GraphMonitor, rate_warnings_of  # noqa: E402
from amscr_ros.nodes.predictor import PredictorNode  # noqa: E402
from amscr_ros.nodes.sweep import SweepNode  # noqa: E402
from amscr_ros.rig.coils import in_plane_field  # noqa: E402

pytestmark = pytest.mark.ros

S = 1_000_000_000  # ns


def values_of(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


# -- the rate meter (no ROS needed) ----------------------------------------------------------
def test_rate_meter_rates_and_judgement() -> None:
    meter = common.RateMeter("steps", 200.0)
    assert math.isnan(meter.sample(10 * S))  # the first sample starts the window
    meter.tick(200)
    assert meter.sample(11 * S) == pytest.approx(200.0) and not meter.below
    meter.tick(170)  # 85 % of the configured rate
    assert meter.sample(12 * S) == pytest.approx(170.0) and meter.below
    meter.tick(181)  # 90.5 %: within the tolerance
    meter.sample(13 * S)
    assert not meter.below
    assert meter.total == 551


def test_a_rate_is_judged_only_while_expected_over_the_whole_window() -> None:
    running = [False]
    meter = common.RateMeter("requests", 100.0, expected=lambda: running[0])
    meter.sample(0)
    running[0] = True  # started during this window: not judged yet
    meter.tick(10)
    meter.sample(S)
    assert not meter.below
    meter.tick(10)  # a whole window of running at 10 % of the rate
    meter.sample(2 * S)
    assert meter.below
    unexpected = common.RateMeter("postures", 0.0, expected=False)
    unexpected.sample(0)
    unexpected.tick(3)
    assert unexpected.sample(S) == pytest.approx(3.0) and not unexpected.below


# -- the helper on a node ----------------------------------------------------------------------
def test_diagnostics_status_has_rates_drops_values_and_checks(graph) -> None:
    node = graph.add(Node("diag_probe", context=graph.context))
    diag = common.Diagnostics(node, name="things", hardware_id="bench")
    meter = diag.rate("frames", 30.0)
    diag.dropped("frames", 2)
    diag.dropped("frames")
    diag.value("answer", lambda: 42)
    diag.value("broken", lambda: 1 / 0)
    verdict: list[tuple[int, str] | None] = [None]
    diag.check(lambda: verdict[0])
    first = diag.status()
    assert first.name == "diag_probe: things" and first.hardware_id == "bench"
    assert first.level == DiagnosticStatus.OK and first.message == "ok"
    values = values_of(first)
    assert values["frames dropped"] == "3" and values["answer"] == "42"
    assert values["broken"].startswith("error:")
    assert values["frames configured (Hz)"] == "30" and values["frames below rate"] == "false"
    verdict[0] = (common.Diagnostics.ERROR, "camera gone")
    meter.tick(1)  # about 1 Hz of a configured 30 Hz after the next report
    graph.start()
    second = graph.wait_for(
        lambda: (st := diag.status()).level == DiagnosticStatus.ERROR and st, what="status"
    )
    assert "camera gone" in second.message


def test_the_bring_up_reads_rate_warnings_from_diagnostics(graph) -> None:
    """A node below its configured rate: the bring-up's monitor reports it."""
    pub = graph.probe.node.create_publisher(
        DiagnosticArray, topics.DIAGNOSTICS, common.publisher_qos(topics.DIAGNOSTICS)
    )
    slow = DiagnosticStatus(name="coil_driver: coils", level=DiagnosticStatus.WARN)
    slow.values = [
        kv("currents achieved (Hz)", "143.2"),
        kv("currents configured (Hz)", "200"),
        kv("currents below rate", "true"),
        kv("frames achieved (Hz)", "30"),
        kv("frames configured (Hz)", "30"),
        kv("frames below rate", "false"),
    ]
    (warning,) = rate_warnings_of(slow)
    assert warning.describe() == ("coil_driver: currents at 143.2 Hz, below its configured 200 Hz")
    graph.start()
    monitor = GraphMonitor(domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    try:
        graph.wait_matched(pub)
        msg = DiagnosticArray(status=[slow])
        warnings = graph.wait_for(
            lambda: pub.publish(msg) or monitor.take_rate_warnings(), what="the warning"
        )
        assert [w.describe() for w in warnings] == [warning.describe()]
    finally:
        monitor.close()


def kv(key: str, value: str):  # noqa: ANN201 - a KeyValue
    from diagnostic_msgs.msg import KeyValue

    return KeyValue(key=key, value=value)


# -- predictor and sweep ---------------------------------------------------------------------
def test_the_predictor_reports_its_live_continuation_time(graph) -> None:
    node = graph.add(PredictorNode(context=graph.context))
    pub = graph.probe.node.create_publisher(
        FieldState, topics.FIELD_APPLIED, common.publisher_qos(topics.FIELD_APPLIED)
    )
    graph.start()
    graph.wait_matched(pub)
    fields = [(30_000.0, math.radians(d)) for d in (0, 10, 20, 30)] + [(20_000.0, 0.5)]
    for magnitude, phi in fields:  # at the table's magnitude, then another one
        stamp = graph.probe.node.get_clock().now().to_msg()
        pub.publish(convert.field_state(in_plane_field(magnitude, phi), magnitude, phi, stamp))
    graph.wait_for(lambda: node._count == len(fields), what="all fields handled")
    values = values_of(node._diag.status())
    assert values["fields"] == "5" and values["snaps"] == "0"
    assert int(values["continuation updates"]) >= 1  # the other magnitude at least
    assert float(values["continuation time (s)"]) > 0.0
    assert 0.0 < float(values["continuation share"]) <= 1.0
    assert "loaded from the cache" in values["table"] or "cached as" in values["table"]


def test_the_sweep_reports_its_state_and_a_failure(graph, tmp_path) -> None:
    plan = tmp_path / "p.yaml"
    plan.write_text(
        "name: p\nsteps:\n  - {name: on, set: {magnitude_a_per_m: 1000, direction_deg: 0},"
        " dwell_s: 0.1}\n"
    )
    node = graph.add(
        SweepNode(
            context=graph.context,
            on_finished=lambda node: None,
            parameter_overrides=[
                Parameter("experiment", value=str(plan)),
                Parameter("record", value=False),
                Parameter("require_active_driver", value=False),
                Parameter("driver_timeout_s", value=0.0),
                Parameter("start_delay_s", value=0.0),
                Parameter("service_timeout_s", value=0.2),
            ],
        )
    )
    graph.start()  # nobody subscribes to field/request: a failure
    graph.wait_for(node.finished.is_set, what="the sweep to give up")
    status = node._diag.status()
    values = values_of(status)
    assert status.level == DiagnosticStatus.ERROR and "no subscriber" in status.message
    assert values["state"] == "aborted" and values["experiment"] == "p"
    assert values["requests configured (Hz)"] == "100" and values["requests below rate"] == "false"
