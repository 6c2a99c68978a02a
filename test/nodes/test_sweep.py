"""sweep node.

Field requests follow the plan, events in order, recorder started and stopped, exits by
itself.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from amscr_msgs.msg import ExperimentEvent, FieldRequest  # noqa: E402
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file  # noqa: E402

from amscr_ros.bags import topics  # noqa: E402
from amscr_ros.bags.reader import open_bag  # noqa: E402
from amscr_ros.config_paths import config_path  # noqa: E402
from amscr_ros.nodes import common  # noqa: E402
from amscr_ros.nodes.recorder import RecorderNode  # noqa: E402
from amscr_ros.nodes.sweep import SweepConfigError, SweepNode  # noqa: E402
from amscr_ros.rig.experiment import load_experiment  # noqa: E402

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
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
        "enable_driver": False,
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


def test_requests_follow_the_plan_events_in_order_and_the_recording(
    graph, tiny: Path, tmp_path: Path
) -> None:
    rec = graph.add(
        RecorderNode(
            context=graph.context,
            parameter_overrides=[
                Parameter("topics", value=[topics.FIELD_REQUEST, topics.EXPERIMENT_EVENTS]),
                Parameter("output_dir", value=str(tmp_path / "bags")),
                Parameter("bag_name", value="sweep"),
                Parameter("autostart", value=False),
            ],
        )
    )
    node = sweep_node(graph, tiny)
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


def test_absent_services_are_warnings_and_close_aborts(graph, tiny: Path) -> None:
    node = sweep_node(
        graph, tiny, record=True, enable_driver=True, service_timeout_s=0.2, start_delay_s=0.0
    )
    listen(graph)
    graph.start()
    graph.wait_for(
        lambda: len(graph.probe.got(topics.EXPERIMENT_EVENTS)) >= 3, what="START and two phases"
    )
    assert node.state == "run"
    node.close()
    node.close()
    assert node.summary is not None and not node.summary.completed
    assert node.summary.recording == "no recorder"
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


def run_sweep(experiment: Path, *extra: str) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "amscr_ros.nodes.sweep",
        "--ros-args",
        "-p",
        f"experiment:={experiment}",
        "-p",
        "record:=false",
        "-p",
        "enable_driver:=false",
        "-p",
        "start_delay_s:=0.2",
        *extra,
    ]
    return subprocess.Popen(
        cmd,
        cwd=REPO,
        env=dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def finish(proc: subprocess.Popen, timeout: float) -> str:
    try:
        out, _ = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return out


def test_the_process_exits_by_itself_with_status_0(tiny: Path) -> None:
    proc = run_sweep(tiny)
    out = finish(proc, timeout=8.0)
    assert proc.returncode == 0, out
    assert "sweep 'tiny' completed" in out


def test_ctrl_c_publishes_abort_and_exits_cleanly(graph, tiny: Path) -> None:
    listen(graph)
    graph.start()
    proc = run_sweep(tiny)
    try:
        graph.wait_for(
            lambda: any(
                e.kind == ExperimentEvent.KIND_PHASE
                for e in graph.probe.got(topics.EXPERIMENT_EVENTS)
            ),
            timeout=8.0,
            what="the sweep process to start",
        )
        proc.send_signal(signal.SIGINT)
        graph.wait_for(
            lambda: graph.probe.last(topics.EXPERIMENT_EVENTS).kind == ExperimentEvent.KIND_ABORT,
            what="ABORT from the interrupted process",
        )
    finally:
        out = finish(proc, timeout=5.0)
    assert proc.returncode == 0, out
    assert "ABORTED" in out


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
