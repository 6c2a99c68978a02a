"""Fault injection: bad parameters and arguments of every node, through real processes.

Each case starts a node the way a user does (its console script, ``--ros-args`` with a
params file or ``-p``; started through :mod:`amscr_ros.bringup`) and asserts exit status
2 and exactly one line of output, which names the culprit (and the allowed range where
there is one): never an rclpy traceback, never a silent default. The cases of issue 8
(15 of 22 gave a 24-line traceback and exit 1) are all here, plus the ones the specs add
(open bounds, choices, typos). A few positive cases check that what must be accepted
is: an int for a float parameter, an infinite watchdog time-out from the rig file.

The processes run concurrently (a handful at a time) to keep the module's wall time
down; each asserts only on its own output.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from amscr_ros.bringup import NodeProcess, NodeSpec, node_command, ros_environment  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.timeout(600)]

PROCESS_TIMEOUT_S = 120.0  # a bad-input process exits long before (generous: loaded CI)
PARALLEL = 4
ENV = ros_environment(domain=int(os.environ["ROS_DOMAIN_ID"]))


def node_head(node: str) -> list[str]:
    """The node's console script (what a user and ``ros2 run`` start)."""
    return node_command(NodeSpec(node, launcher="script"))[:-1]  # without "--ros-args"


def params_file(folder: Path, node: str, body: str, name: str) -> str:
    path = folder / f"{name}.yaml"
    lines = "".join(f"    {line}\n" for line in body.splitlines())
    path.write_text(f"{node}:\n  ros__parameters:\n{lines}")
    return str(path)


@dataclass
class Case:
    """One bad start: node, arguments after the executable, what the line must contain."""

    id: str
    node: str
    args: list[str]
    needles: tuple[str, ...]
    files: dict[str, str] = field(default_factory=dict)  # name -> params body ({file} args)


def p(*pairs: str) -> list[str]:
    out = ["--ros-args"]
    for pair in pairs:
        out += ["-p", pair]
    return out


def f(name: str) -> list[str]:
    return ["--ros-args", "--params-file", "{" + name + "}"]


CASES = [
    # -- issue 8's cases --------------------------------------------------------------
    Case(
        "limit_above_rig",
        "coil_driver",
        f("limit"),
        ("parameter current_limit_a", "(0, 20] A", "25"),
        {"limit": "current_limit_a: 25.0"},
    ),
    Case(
        "rate_out_of_range",
        "coil_driver",
        f("rate"),
        ("parameter rate_hz", "[1, 2000] Hz", "5000"),
        {"rate": "rate_hz: 5000.0"},
    ),
    Case(
        "flush_zero",
        "recorder",
        f("flush"),
        ("parameter flush_period_s", "[0.01, 3600] s"),
        {"flush": "flush_period_s: 0.0"},
    ),
    Case(
        "scene_int", "coil_driver", f("scene"), ("parameter scene", "got 5"), {"scene": "scene: 5"}
    ),
    Case(
        "ramp_nan",
        "coil_driver",
        f("nan"),
        ("parameter ramp_tau_s", "[0, 60] s", "nan"),
        {"nan": "ramp_tau_s: .nan"},
    ),
    Case(
        "malformed_file",
        "coil_driver",
        f("bad"),
        ("YAML syntax error at line", "bad.yaml"),
        {"bad": "rate_hz: [1,"},
    ),
    Case(
        "typo",
        "coil_driver",
        f("typo"),
        ("unknown parameter 'current_limt_a'", "did you mean 'current_limit_a'"),
        {"typo": "current_limt_a: 10.0"},
    ),
    Case("unknown_argument", "coil_driver", ["--bogus"], ("unknown argument '--bogus'",)),
    # -- -p values --------------------------------------------------------------------
    Case("p_string_for_float", "coil_driver", p("rate_hz:=fast"), ("parameter rate_hz", "'fast'")),
    Case("p_typo", "rig_sim", p("fsp:=10.0"), ("unknown parameter 'fsp'", "did you mean 'fps'")),
    Case("p_without_value", "tracker", ["--ros-args", "-p", "step_mm"], ("-p step_mm",)),
    Case("unknown_ros_argument", "predictor", ["--ros-args", "--bogus"], ("--bogus",)),
    Case("rclpy_own_parameter", "coil_driver", p("use_sim_time:=5"), ("use_sim_time",)),
    Case(
        "missing_params_file",
        "sweep",
        ["--ros-args", "--params-file", "/nonexistent/sweep.yaml"],
        ("/nonexistent/sweep.yaml", "cannot read"),
    ),
    # -- each node's own rules --------------------------------------------------------
    Case("unknown_scene", "coil_driver", p("scene:=no_such_scene"), ("scene 'no_such_scene'",)),
    Case(
        "compression_choice", "recorder", p("compression:=lz4"), ("parameter compression", "zstd")
    ),
    Case("unknown_topic", "recorder", p("topics:=[/nope]"), ("unknown topic '/nope'",)),
    Case("fps_zero", "rig_sim", p("fps:=0.0"), ("parameter fps", "[0.1, 1000] 1/s")),
    Case("width_not_whole", "rig_sim", p("width_px:=640.5"), ("parameter width_px", "whole")),
    Case(
        "base_outside_image", "rig_sim", p("base_u_px:=700.0"), ("base_u_px", "inside the image")
    ),
    Case("contrast_above", "tracker", p("min_contrast:=1.5"), ("min_contrast", "(0, 0.999]")),
    Case("tip_cap_choice", "tracker", p("tip_cap:=pointy"), ("tip_cap", "round, flat")),
    Case(
        "field_topic_choice",
        "predictor",
        p("field_topic:=camera/image_raw"),
        ("parameter field_topic", "field/applied"),
    ),
    Case(
        "table_magnitude_negative",
        "predictor",
        p("table_magnitude_a_per_m:=-1.0"),
        ("table_magnitude_a_per_m", "A/m"),
    ),
    Case("unknown_robot", "predictor", p("robot:=no_such_robot"), ("robot 'no_such_robot'",)),
    Case("sweep_rate", "sweep", p("experiment:=short_sweep", "rate_hz:=5000.0"), ("rate_hz",)),
    Case("sweep_experiment", "sweep", p("experiment:=no_such_plan"), ("no_such_plan",)),
]


@dataclass
class Outcome:
    returncode: int | None
    output: str


def run_case(case: Case, folder: Path) -> Outcome:
    files = {name: params_file(folder, case.node, body, name) for name, body in case.files.items()}
    args = [a.format(**files) if a.startswith("{") else a for a in case.args]
    spec = NodeSpec(case.node, argv=(*node_head(case.node), *args), label=case.id)
    proc = NodeProcess(spec, env=ENV, log_path=folder / f"{case.id}.log", cwd=folder).start()
    try:
        code = proc.wait_exit(timeout_s=PROCESS_TIMEOUT_S)
    finally:
        proc.stop()
    return Outcome(code, proc.output())


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Outcome]:
    root = tmp_path_factory.mktemp("bad_input")
    folders = {}
    for case in CASES:
        folders[case.id] = root / case.id
        folders[case.id].mkdir()
    with ThreadPoolExecutor(max_workers=PARALLEL) as pool:
        futures = {c.id: pool.submit(run_case, c, folders[c.id]) for c in CASES}
        return {name: fut.result() for name, fut in futures.items()}


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_and_exit_2(case: Case, outcomes: dict[str, Outcome]) -> None:
    got = outcomes[case.id]
    lines = got.output.strip().splitlines()
    assert got.returncode == 2, got.output
    assert len(lines) == 1, got.output
    assert lines[0].startswith(f"{case.node}: error: "), got.output
    for needle in case.needles:
        assert needle in lines[0], f"{needle!r} not in {lines[0]!r}"
    assert "Traceback" not in got.output


# -- what must be accepted -------------------------------------------------------------
def test_an_int_for_a_float_and_an_infinite_watchdog_are_accepted(tmp_path: Path) -> None:
    rig = tmp_path / "rig.yaml"
    rig.write_text("current_limit_a: 20.0\ncommand_timeout_s: .inf\n")
    spec = NodeSpec(
        "coil_driver",
        launcher="script",
        argv=(*node_head("coil_driver"), *p("rate_hz:=250", f"rig_config:={rig}")),
    )
    with NodeProcess(spec, env=ENV, log_path=tmp_path / "driver.log", cwd=tmp_path) as proc:
        proc.wait_for_output(r"coil driver \(", timeout_s=PROCESS_TIMEOUT_S)
        code = proc.stop()
    out = proc.output()
    assert "250 Hz" in out, out
    assert code == 0, out
    assert "error" not in out.lower() and "Traceback" not in out
