"""ROS parameters declared from specs (amscr_ros.nodes.params), in-process.

Descriptors carry the spec's range; overrides are validated before rclpy sees them
(ints accepted for floats, unknown names refused with the nearest valid one); run-time
changes go through the same specs. And every shipped config/nodes/<node>.yaml names only
declared parameters with values their specs accept.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")

from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from amscr_ros.config_paths import config_dir  # noqa: E402
from amscr_ros.nodes import params  # noqa: E402
from amscr_ros.params import ParameterError, ParamSpec  # noqa: E402

pytestmark = pytest.mark.ros

NODES = ("coil_driver", "rig_sim", "camera", "tracker", "predictor", "recorder", "sweep")
SPECS = (
    ParamSpec("rate_hz", 200.0, "step rate", unit="Hz", low=1.0, high=2000.0, read_only=False),
    ParamSpec("timeout_s", 0.5, "watchdog", unit="s", low=0.0, low_open=True, allow_inf=True),
    ParamSpec("mode", "a", "mode", choices=("a", "b"), read_only=False),
    ParamSpec("count", 3, "count", low=1, high=10),
    ParamSpec("names", ["/x"], "names", nonempty=True),
)


def make(ctx, **overrides: object) -> Node:
    return Node(
        "probe_params",
        context=ctx,
        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
    )


def test_declares_with_descriptors_from_the_specs(ros_context) -> None:
    node = make(ros_context, rate_hz=500)  # an int for a float parameter
    try:
        values = params.declare_parameters(node, SPECS)
        assert values["rate_hz"] == 500.0 and type(values["rate_hz"]) is float
        assert node.get_parameter("rate_hz").type_ == Parameter.Type.DOUBLE
        d = node.describe_parameter("rate_hz")
        assert d.type == ParameterType.PARAMETER_DOUBLE and not d.read_only
        rng = d.floating_point_range[0]
        assert (rng.from_value, rng.to_value) == (1.0, 2000.0)
        assert "Hz" in d.description and d.additional_constraints == "[1, 2000] Hz"
        t = node.describe_parameter("timeout_s")
        assert t.read_only and not t.floating_point_range  # one-sided: in the text only
        assert t.additional_constraints == "(0, inf] s"
        c = node.describe_parameter("count")
        assert (c.integer_range[0].from_value, c.integer_range[0].to_value) == (1, 10)
        assert node.describe_parameter("mode").additional_constraints == "one of a, b"
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    ("overrides", "text"),
    [
        ({"rate_hz": 5000.0}, "parameter rate_hz must be in [1, 2000] Hz, got 5000 Hz"),
        ({"rate_hz": "fast"}, "parameter rate_hz must be a number in [1, 2000] Hz"),
        ({"timeout_s": 0.0}, "parameter timeout_s must be in (0, inf] s"),
        ({"mode": "c"}, "parameter mode must be one of a, b, got 'c'"),
        ({"count": 2.5}, "parameter count must be a whole number in [1, 10]"),
        ({"names": [1, 2]}, "parameter names[0] must be a string"),
        ({"rate_hx": 5.0}, "unknown parameter 'rate_hx'; did you mean 'rate_hz'?"),
    ],
)
def test_bad_overrides_are_one_line_errors(ros_context, overrides, text) -> None:
    node = make(ros_context, **overrides)
    try:
        with pytest.raises(ParameterError) as info:
            params.declare_parameters(node, SPECS)
        assert str(info.value).startswith(text)
        assert "\n" not in str(info.value)
    finally:
        node.destroy_node()


def test_rclpy_own_parameters_pass_and_run_time_changes_use_the_specs(ros_context) -> None:
    node = make(ros_context, use_sim_time=False, timeout_s=float("inf"))
    try:
        values = params.declare_parameters(node, SPECS)
        assert values["timeout_s"] == float("inf")
        ok = node.set_parameters([Parameter("rate_hz", value=300)])[0]  # int: converted
        assert ok.successful and node.get_parameter("rate_hz").value == 300.0
        bad = node.set_parameters([Parameter("rate_hz", value=3000.0)])[0]
        assert not bad.successful and "rate_hz" in bad.reason and "2000" in bad.reason  # rclpy's
        inf = node.set_parameters([Parameter("timeout_s", value=0.0)])[0]
        assert not inf.successful  # read-only
        mode = node.set_parameters([Parameter("mode", value="z")])[0]
        assert not mode.successful and mode.reason.startswith("parameter mode must be one of a, b")
        assert node.set_parameters([Parameter("mode", value="b")])[0].successful
        assert not node.set_parameters([Parameter("count", value=5)])[0].successful  # read-only
    finally:
        node.destroy_node()


def test_initial_value_reads_an_override_without_declaring(ros_context) -> None:
    node = make(ros_context, mode="b")
    try:
        assert params.initial_value(node, SPECS[2]) == "b"
        assert params.initial_value(node, SPECS[0]) == 200.0
        assert not node.has_parameter("mode")
    finally:
        node.destroy_node()


@pytest.mark.parametrize("name", NODES)
def test_shipped_params_files_name_declared_parameters_with_valid_values(name: str) -> None:
    path = config_dir() / "nodes" / f"{name}.yaml"
    data = yaml.safe_load(path.read_text())
    assert list(data) == [name], f"{path}: one section, named after the node"
    values = data[name]["ros__parameters"]
    specs = {s.name: s for s in importlib.import_module(f"amscr_ros.nodes.{name}").SPECS}
    unknown = sorted(set(values) - set(specs))
    assert not unknown, f"{path}: not parameters of {name}: {unknown}"
    for key, value in values.items():
        specs[key].validate(value)  # raises naming the parameter and its range


KEY_LINE = re.compile(r"^    (?P<key>\w+):[^#]*(#(?P<comment>.*))?$")


@pytest.mark.parametrize("name", NODES)
def test_shipped_params_files_state_the_ranges_of_the_specs(name: str) -> None:
    """The comment beside a number or a choice says what the spec allows, in its words."""
    path = config_dir() / "nodes" / f"{name}.yaml"
    specs = {s.name: s for s in importlib.import_module(f"amscr_ros.nodes.{name}").SPECS}
    wrong = []
    for line in path.read_text().splitlines():
        m = KEY_LINE.match(line)
        if m is None or m["key"] not in specs:
            continue
        spec = specs[m["key"]]
        if spec.is_number or spec.choices:
            if spec.allowed() not in (m["comment"] or ""):
                wrong.append(f"{m['key']}: comment should state {spec.allowed()!r}")
    assert not wrong, f"{path}: " + "; ".join(wrong)


def test_the_parameter_tables_in_the_docs_are_current() -> None:
    path = Path(__file__).resolve().parents[2] / "tools" / "parameter_docs.py"
    spec = importlib.util.spec_from_file_location("parameter_docs", path)
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    have = tool.current_blocks(tool.PAGE.read_text(encoding="utf-8"))
    stale = [node for node in tool.NODES if have.get(node) != tool.render(node)]
    assert not stale, f"docs/parameters.md: stale tables {stale}; run .venv/bin/python {path}"


def test_the_public_surface_of_nodes_is_light_and_complete() -> None:
    import subprocess
    import sys

    import amscr_ros.nodes as nodes

    assert sorted(nodes.__all__) == sorted(nodes._EXPORTS)
    for name in nodes.__all__:
        assert getattr(nodes, name) is not None
    code = "import sys, amscr_ros.nodes, amscr_ros.nodes.entry; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "False", out.stderr  # the entry point loads no rclpy
