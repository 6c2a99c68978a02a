"""sweep node.

Field requests follow the plan, events in order, recorder started and stopped, exits by
itself.
"""

from __future__ import annotations

import math
import signal
import threading
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import CoilCurrents, ExperimentEvent, FieldRequest  # noqa: E402
from rclpy.lifecycle import LifecycleNode  # noqa: E402
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file  # noqa: E402

from amscr_ros.bags import open_bag, topics  # noqa: E402
from amscr_ros.bringup import NodeSpec  # noqa: E402
from amscr_ros.config_paths import config_path  # noqa: E402
from amscr_ros.nodes import common  # noqa: E402
from amscr_ros.nodes.recorder import RecorderNode  # noqa: E402
from amscr_ros.nodes.sweep import SweepConfigError, SweepNode  # noqa: E402
from amscr_ros.rig.experiment import load_experiment  # noqa: E402

pytestmark = pytest.mark.ros

TINY = """\
name: tiny
description: two repeats of a 0.8 s plan (tests)
repeats: 2
steps:
  - {name: field on, set: {magnitude_a_per_m: 30000, direction_deg: 0}, dwell_s: 0.1}
  - {name: turn, ramp: {direction_deg: 45}, duration_s: 0.2, dwell_s: 0.05}
  - {name: back, ramp: {direction_deg: -30}, rate_deg_per_s: 300}
  - {name: weaker, ramp: {magnitude_a_per_m: 15000}, duration_s: 0.15}
  - {name: field off, set: {magnitude_a_per_m: 0}, dwell_s: 0.05}
"""
FIELD_TOL = 1e-9  # A/m and rad: the step targets are requested exactly


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    return path


def sweep_node(graph, experiment: Path, **overrides: object) -> SweepNode:
    values = {
        "experiment": str(experiment),
        "start_delay_s": 0.3,
        "service_timeout_s": 2.0,
        "record": False,
        "require_active_driver": False,
        "driver_timeout_s": 0.0,
        **overrides,
    }
    return graph.add(
        SweepNode(
            context=graph.context,
            on_finished=lambda node: None,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
        )
    )


def listen(graph) -> None:
    graph.probe.listen(FieldRequest, topics.FIELD_REQUEST, common.qos_for(topics.FIELD_REQUEST))
    graph.probe.listen(
        ExperimentEvent, topics.EXPERIMENT_EVENTS, common.qos_for(topics.EXPERIMENT_EVENTS)
    )


class FakeDriver:
    """A managed ``coil_driver`` stand-in: lifecycle services and ``coils/currents`` at 100 Hz."""

    def __init__(self, graph, *, active: bool = True) -> None:
        self.node = graph.add(LifecycleNode("coil_driver", context=graph.context))
        self.pub = self.node.create_publisher(
            CoilCurrents, topics.COIL_CURRENTS, common.publisher_qos(topics.COIL_CURRENTS)
        )
        self.publishing = threading.Event()
        self.publishing.set()
        self.state = CoilCurrents.STATE_ENABLED
        self.node.create_timer(0.01, self._tick)
        # it subscribes to the requests, as the real driver does
        self.node.create_subscription(
            FieldRequest,
            topics.FIELD_REQUEST,
            lambda msg: None,
            common.subscription_qos(topics.FIELD_REQUEST),
        )
        if active:
            self.node.trigger_configure()
            self.node.trigger_activate()

    def _tick(self) -> None:
        if self.publishing.is_set():
            msg = CoilCurrents()
            msg.header.stamp = self.node.get_clock().now().to_msg()
            msg.state = self.state
            self.pub.publish(msg)


def recorder(graph, folder: Path, bag_name: str) -> RecorderNode:
    """A recorder of the sweep's two topics, started and stopped by the sweep."""
    return graph.add(
        RecorderNode(
            context=graph.context,
            parameter_overrides=[
                Parameter("topics", value=[topics.FIELD_REQUEST, topics.EXPERIMENT_EVENTS]),
                Parameter("output_dir", value=str(folder)),
                Parameter("bag_name", value=bag_name),
                Parameter("autostart", value=False),
            ],
        )
    )


def long_plan_of(tiny: Path) -> Path:
    path = tiny.with_name("long.yaml")
    path.write_text(LONG)
    return path


def events_of(graph) -> list[int]:
    return [e.kind for e in graph.probe.got(topics.EXPERIMENT_EVENTS)]


def test_requests_follow_the_plan_events_in_order_and_the_recording(
    graph, tiny: Path, tmp_path: Path
) -> None:
    rec = recorder(graph, tmp_path / "bags", "sweep")
    node = sweep_node(graph, tiny, record=True)
    listen(graph)
    graph.start()
    graph.wait_for(node.finished.is_set, timeout=8.0, what="the end of the sweep")
    summary = node.summary
    assert summary is not None and summary.completed
    assert summary.elapsed_s == pytest.approx(1.6, abs=0.1)

    plan = load_experiment(tiny).segments()
    assert len(plan) == 10
    events = graph.wait_for(
        lambda: (
            (ev := graph.probe.got(topics.EXPERIMENT_EVENTS))[-1:]
            and ev[-1].kind == ExperimentEvent.KIND_END
            and ev
        ),
        what="END event",
    )
    assert [e.kind for e in events] == (
        [ExperimentEvent.KIND_START]
        + [ExperimentEvent.KIND_PHASE] * len(plan)
        + [ExperimentEvent.KIND_END]
    )
    for ev, seg in zip(events[1:-1], plan, strict=True):
        assert (ev.phase, ev.step_index, ev.repeat_index) == (
            seg.phase,
            seg.step_index,
            seg.repeat_index,
        )
        assert (ev.target_magnitude_a_per_m, ev.target_direction_rad) == pytest.approx(
            seg.end, abs=FIELD_TOL
        )
        assert ev.experiment == "tiny"

    requests = [
        (m.magnitude_a_per_m, m.direction_rad) for m in graph.probe.got(topics.FIELD_REQUEST)
    ]
    assert len(requests) == summary.requests
    assert len(requests) >= 0.8 * 100 * 1.6  # 100 Hz along the plan
    # every step's end field is requested exactly, in the order of the plan
    i = 0
    for seg in plan:
        while not (
            abs(requests[i][0] - seg.end[0]) <= FIELD_TOL
            and abs(requests[i][1] - seg.end[1]) <= FIELD_TOL
        ):
            i += 1
            assert i < len(requests), (
                f"target of {seg.phase!r} (repeat {seg.repeat_index}) never requested"
            )
    assert requests[-1] == pytest.approx((0.0, math.radians(-30.0)), abs=FIELD_TOL)
    # and nothing outside the plan's range
    assert all(
        0.0 <= m <= 30_000.0
        and math.radians(-30.0) - FIELD_TOL <= d <= math.radians(45.0) + FIELD_TOL
        for m, d in requests
    )

    # the sweep started the recording before START and stopped it after END
    assert not rec.recording and "bag" in summary.recording
    bag = open_bag(tmp_path / "bags" / "sweep")
    assert bag.count(topics.EXPERIMENT_EVENTS) == len(events)
    assert bag.count(topics.FIELD_REQUEST) == len(requests)
    kinds = [m.msg.kind for m in bag.messages(topics.EXPERIMENT_EVENTS)]
    assert kinds[0] == ExperimentEvent.KIND_START and kinds[-1] == ExperimentEvent.KIND_END


def test_a_missing_recorder_is_a_failure(graph, tiny: Path) -> None:
    """Record true and no recorder: the experiment would not be recorded, so it never starts."""
    node = sweep_node(graph, tiny, record=True, service_timeout_s=0.2, start_delay_s=0.0)
    listen(graph)
    graph.start()
    graph.wait_for(node.finished.is_set, timeout=30.0, what="the sweep to give up")
    assert node.failure.startswith("the graph is not there after 0.2 s: no recorder"), node.failure
    assert ExperimentEvent.KIND_START not in events_of(graph)


def test_close_aborts_a_running_sweep(graph, long_plan: Path) -> None:
    node = sweep_node(graph, long_plan, start_delay_s=0.0)
    listen(graph)
    graph.start()
    graph.wait_for(
        lambda: len(graph.probe.got(topics.EXPERIMENT_EVENTS)) >= 2, what="START and a phase"
    )
    assert node.state == "run"
    node.close()
    node.close()
    assert node.summary is not None and not node.summary.completed and not node.failure
    assert node.summary.recording == "not requested"
    abort = graph.wait_for(
        lambda: (
            (ev := graph.probe.last(topics.EXPERIMENT_EVENTS)) is not None
            and ev.kind == ExperimentEvent.KIND_ABORT
            and ev
        ),
        what="ABORT event",
    )
    assert abort.target_magnitude_a_per_m == 0.0
    last = graph.wait_for(
        lambda: (
            (r := graph.probe.last(topics.FIELD_REQUEST)) is not None
            and r.magnitude_a_per_m == 0.0
            and r
        ),
        what="field off after the abort",
    )
    assert last.magnitude_a_per_m == 0.0


def test_missing_experiment_is_an_error(ros_context) -> None:
    with pytest.raises(SweepConfigError, match="parameter experiment is required"):
        SweepNode(context=ros_context)


LONG = """\
name: long
description: a plan long enough to be interrupted (tests)
steps:
  - {name: field on, set: {magnitude_a_per_m: 30000, direction_deg: 0}, dwell_s: 30}
  - {name: field off, set: {magnitude_a_per_m: 0}, dwell_s: 0.1}
"""


@pytest.fixture
def long_plan(tmp_path: Path) -> Path:
    path = tmp_path / "long.yaml"
    path.write_text(LONG)
    return path


def sweep_spec(experiment: Path, **overrides: object) -> NodeSpec:
    values: dict[str, object] = {
        "experiment": str(experiment),
        "record": False,
        "require_active_driver": False,
        "driver_timeout_s": 0.0,
        "start_delay_s": 0.0,
        "service_timeout_s": 20.0,
        **overrides,
    }
    return NodeSpec("sweep", overrides=values)


def test_the_process_exits_by_itself_with_status_0(graph, start_node, tiny: Path) -> None:
    listen(graph)  # a subscriber of the requests: the sweep waits for one
    graph.start()
    proc = start_node(sweep_spec(tiny))
    assert proc.wait_exit(timeout_s=60.0) == 0, proc.output()
    assert "sweep 'tiny' completed" in proc.output()


def test_nobody_listening_is_a_failure_with_one_line(start_node, tiny: Path) -> None:
    proc = start_node(sweep_spec(tiny, service_timeout_s=0.5))
    assert proc.wait_exit(timeout_s=60.0) == 1, proc.output()
    errors = [line for line in proc.output().splitlines() if line.startswith("sweep: error:")]
    assert len(errors) == 1 and "no subscriber of /field/request" in errors[0], errors
    assert "Traceback" not in proc.output()


def test_ctrl_c_publishes_abort_and_exits_cleanly(graph, start_node, long_plan: Path) -> None:
    listen(graph)
    graph.start()
    proc = start_node(sweep_spec(long_plan))
    proc.wait_for(
        lambda: graph.probe.got(topics.FIELD_REQUEST),
        timeout_s=60.0,
        what="the sweep process to request fields",
    )
    proc.signal(signal.SIGINT)
    # the exit first: on a loaded machine the abort can take longer than a message wait,
    # and a process's last messages may arrive after it has exited
    assert proc.wait_exit(timeout_s=60.0) == 0, proc.output()
    assert "ABORTED" in proc.output()
    graph.wait_for(
        lambda: graph.probe.last(topics.EXPERIMENT_EVENTS).kind == ExperimentEvent.KIND_ABORT,
        timeout=30.0,
        what="ABORT from the interrupted process",
    )
    last = graph.wait_for(
        lambda: (r := graph.probe.last(topics.FIELD_REQUEST)).magnitude_a_per_m == 0.0 and r,
        timeout=30.0,
        what="field off after the abort",
    )
    assert last.magnitude_a_per_m == 0.0


def test_an_abort_waits_for_the_recorder_to_confirm_the_stop(
    graph, start_node, long_plan: Path, tmp_path: Path
) -> None:
    """The sweep spins while it waits for recorder/stop (it used to sleep: "did not confirm")."""
    rec = recorder(graph, tmp_path / "bags", "aborted")
    listen(graph)
    graph.start()
    proc = start_node(sweep_spec(long_plan, record=True))
    graph.wait_for(lambda: rec.recording, timeout=60.0, what="the sweep to start the recording")
    proc.wait_for(
        lambda: graph.probe.got(topics.FIELD_REQUEST), timeout_s=60.0, what="field requests"
    )
    proc.signal(signal.SIGINT)
    assert proc.wait_exit(timeout_s=30.0) == 0, proc.output()
    out = proc.output()
    assert "did not confirm" not in out, out
    assert not rec.recording
    kinds = [
        m.msg.kind
        for m in open_bag(tmp_path / "bags" / "aborted").messages(topics.EXPERIMENT_EVENTS)
    ]
    assert kinds[0] == ExperimentEvent.KIND_START and kinds[-1] == ExperimentEvent.KIND_ABORT


# -- the coil driver ---------------------------------------------------------------------
def test_refuses_to_start_while_the_driver_is_not_active(graph, tiny: Path) -> None:
    FakeDriver(graph, active=False)  # unconfigured
    node = sweep_node(graph, tiny, require_active_driver=True, driver_timeout_s=0.5)
    listen(graph)
    graph.start()
    graph.wait_for(node.finished.is_set, timeout=30.0, what="the sweep to give up")
    assert "not active" in node.failure and "unconfigured" in node.failure, node.failure
    assert ExperimentEvent.KIND_START not in events_of(graph)
    assert all(r.magnitude_a_per_m == 0.0 for r in graph.probe.got(topics.FIELD_REQUEST))


def test_refuses_to_start_without_a_driver(graph, tiny: Path) -> None:
    graph.probe.node.create_subscription(
        FieldRequest, topics.FIELD_REQUEST, lambda msg: None, 10
    )  # someone listens, but no coil_driver/get_state
    node = sweep_node(
        graph, tiny, require_active_driver=True, driver_timeout_s=0.0, service_timeout_s=0.5
    )
    listen(graph)
    graph.start()
    graph.wait_for(node.finished.is_set, timeout=30.0, what="the sweep to give up")
    assert "coil driver not found" in node.failure, node.failure
    assert ExperimentEvent.KIND_START not in events_of(graph)


def test_a_driver_that_never_publishes_is_named(graph, tiny: Path) -> None:
    driver = FakeDriver(graph, active=True)
    driver.publishing.clear()  # there, subscribed, active, but no currents
    node = sweep_node(
        graph, tiny, require_active_driver=True, driver_timeout_s=0.5, service_timeout_s=0.5
    )
    listen(graph)
    graph.start()
    graph.wait_for(node.finished.is_set, timeout=30.0, what="the sweep to give up")
    assert "no /coils/currents from the coil driver" in node.failure, node.failure
    assert ExperimentEvent.KIND_START not in events_of(graph)


def test_runs_with_an_active_driver_and_aborts_when_it_goes_silent(graph, tiny: Path) -> None:
    driver = FakeDriver(graph, active=True)
    node = sweep_node(graph, long_plan_of(tiny), require_active_driver=True, driver_timeout_s=0.5)
    listen(graph)
    graph.start()
    graph.wait_for(
        lambda: ExperimentEvent.KIND_PHASE in events_of(graph), timeout=30.0, what="the run"
    )
    assert node.state == "run"
    driver.publishing.clear()  # the driver hangs (or died): no more currents
    graph.wait_for(node.finished.is_set, timeout=30.0, what="the sweep to notice")
    assert node.failure.startswith("coil driver lost: no /coils/currents for"), node.failure
    abort = graph.wait_for(
        lambda: (
            (ev := graph.probe.last(topics.EXPERIMENT_EVENTS)).kind == ExperimentEvent.KIND_ABORT
            and ev
        ),
        what="ABORT",
    )
    assert "coil driver lost" in abort.detail
    last = graph.wait_for(
        lambda: (r := graph.probe.last(topics.FIELD_REQUEST)).magnitude_a_per_m == 0.0 and r,
        what="field off",
    )
    assert last.magnitude_a_per_m == 0.0


def test_aborts_when_the_driver_reports_an_emergency_stop(graph, tiny: Path) -> None:
    driver = FakeDriver(graph, active=True)
    node = sweep_node(graph, long_plan_of(tiny), require_active_driver=True, driver_timeout_s=0.5)
    listen(graph)
    graph.start()
    graph.wait_for(
        lambda: ExperimentEvent.KIND_PHASE in events_of(graph), timeout=30.0, what="the run"
    )
    driver.state = CoilCurrents.STATE_ESTOP
    graph.wait_for(node.finished.is_set, timeout=30.0, what="the sweep to notice")
    assert node.failure == "coil driver is emergency stop during the sweep; aborting"


def test_a_failed_sweep_exits_1_with_one_line(start_node, graph, tiny: Path) -> None:
    FakeDriver(graph, active=False)
    graph.start()
    proc = start_node(sweep_spec(tiny, require_active_driver=True, driver_timeout_s=0.5))
    assert proc.wait_exit(timeout_s=60.0) == 1, proc.output()
    errors = [line for line in proc.output().splitlines() if line.startswith("sweep: error:")]
    assert len(errors) == 1 and "coil driver is unconfigured, not active" in errors[0], errors


def test_config_file_declares_only_known_parameters(graph) -> None:
    values = parameter_dict_from_yaml_file(
        str(config_path("nodes", "sweep.yaml")), target_nodes=["sweep"]
    )
    node = graph.add(
        SweepNode(
            context=graph.context,
            on_finished=lambda node: None,
            parameter_overrides=[Parameter.from_parameter_msg(m) for m in values.values()],
        )
    )
    assert [name for name in values if not node.has_parameter(name)] == []
    assert "sweep/set_parameters" in {srv.srv_name for srv in node.services}  # ros2 param works
    assert node.experiment.name == "reference_sweep"
    assert all(node.describe_parameter(name).read_only for name in values)
    node.close()  # never started: aborts quietly (nobody spins it)
