"""ROS parameters from :class:`amscr_ros.params.ParamSpec`: descriptors and checks.

Each node module lists its parameters once, as a module-level tuple of specs, and calls
:func:`declare_parameters` right after ``Node.__init__``. That

1. refuses every override (``--params-file``, ``-p``, ``parameter_overrides=``) that is
   not a parameter of the node, naming the nearest valid one (rclpy's own
   ``use_sim_time``, ``start_type_description_service`` and ``qos_overrides.*`` pass);
2. validates each override with its spec (ints are accepted for float parameters) and
   raises :class:`~amscr_ros.params.ParameterError` (one line, the parameter and its
   allowed range) before rclpy sees a value, so a bad value never becomes an rclpy
   traceback; :func:`amscr_ros.nodes.common.run_node` prints that line and exits 2;
3. declares each parameter with a ``ParameterDescriptor``: description (with unit and
   allowed values), ``read_only``, ``FloatingPointRange`` / ``IntegerRange`` for bounded
   numbers, ``additional_constraints`` for the rest (open bounds, choices), so
   ``ros2 param describe`` shows what the spec says;
4. installs the set-parameters callbacks built from the same specs: a pre-set callback
   that turns an int given for a float parameter into a float (``ros2 param set
   /coil_driver rate_hz 500`` works), and a validating one whose refusal reason is the
   spec's one-line message.

A node that needs one value before it can complete its specs (the coil driver's limit
comes from the rig file the ``rig_config`` parameter names) reads it with
:func:`initial_value` and then declares everything at once.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable, Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from amscr_ros.params import ParameterError, ParamSpec, unknown_name_message

__all__ = [
    "ROS_OWN_PARAMETERS",
    "declare_parameters",
    "descriptor",
    "initial_value",
    "overrides_of",
    "parameter_callbacks",
]

ROS_OWN_PARAMETERS: tuple[str, ...] = ("use_sim_time", "start_type_description_service")
"""Parameters rclpy declares on every node; overrides of them are not ours to refuse."""
ROS_OWN_PREFIXES: tuple[str, ...] = ("qos_overrides.",)

_SPECS_ATTR = "_amscr_param_specs"


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of a spec (description, read-only, range, constraints)."""
    unit = f", {spec.unit}" if spec.unit else ""
    desc = ParameterDescriptor(
        description=f"{spec.description}{unit}",
        read_only=spec.read_only,
        additional_constraints=spec.allowed(),
    )
    low, high = spec.low, spec.high
    if low is None or high is None or not (math.isfinite(low) and math.isfinite(high)):
        return desc  # one-sided: the bound is in additional_constraints and the callback
    if spec.kind == "float":
        desc.floating_point_range = [
            FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
        ]
    elif spec.kind == "int":
        desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return desc


def _plain(value: Any) -> Any:
    """An override's value as plain Python (rclpy gives arrays for numeric lists)."""
    if isinstance(value, array.array):
        return list(value)
    return value


def _ros_value(spec: ParamSpec, value: Any) -> Any:
    """A validated value as rclpy wants it for the spec's type."""
    if spec.kind == "float":
        return float(value)
    if spec.kind == "float_list":
        return [float(v) for v in value]
    if spec.kind == "str_list":
        return [str(v) for v in value]
    return value


def overrides_of(node: Node) -> dict[str, Any]:
    """The initial values given to ``node`` from outside (params files, ``-p``, constructor)."""
    return {name: _plain(p.value) for name, p in node._parameter_overrides.items()}  # noqa: SLF001


def _spec_names(node: Node) -> set[str]:
    return set(getattr(node, _SPECS_ATTR, {}))


def initial_value(node: Node, spec: ParamSpec, *, error: type[Exception] = ParameterError) -> Any:
    """What ``spec``'s parameter will start with: the validated override, else the default.

    Nothing is declared; :func:`declare_parameters` does that later with all specs.
    """
    overrides = overrides_of(node)
    if spec.name in overrides:
        return spec.validate(overrides[spec.name], error=error)
    return spec.default


def _check_unknown(node: Node, specs: Sequence[ParamSpec], error: type[Exception]) -> None:
    names = {s.name for s in specs} | _spec_names(node)
    for name in overrides_of(node):
        if name in names or name in ROS_OWN_PARAMETERS or name.startswith(ROS_OWN_PREFIXES):
            continue
        raise error(unknown_name_message(name, names, what="parameter"))


def declare_parameters(
    node: Node,
    specs: Sequence[ParamSpec],
    *,
    error: type[Exception] = ParameterError,
) -> dict[str, Any]:
    """Declare the node's parameters from their specs; return ``{name: start value}``.

    Call once per node, with all its specs (unknown overrides are judged against them).

    Parameters
    ----------
    node : rclpy.node.Node
        The node, right after ``Node.__init__`` (its overrides are known then).
    specs : sequence of ParamSpec
        All its parameters.
    error : type
        The :class:`~amscr_ros.errors.InputError` subclass to raise (a node's own
        configuration error; default :class:`~amscr_ros.params.ParameterError`).

    Raises
    ------
    error
        An override that names no parameter of the node (with the nearest valid name),
        or whose value the spec refuses (the parameter and its allowed range).
    """
    _check_unknown(node, specs, error)
    overrides = overrides_of(node)
    values: dict[str, Any] = {}
    for spec in specs:
        if spec.name in overrides:
            value = spec.validate(overrides[spec.name], error=error)
        elif spec.default is None:
            raise error(f"parameter {spec.name} has no default; it must be given")
        else:
            value = spec.default
        values[spec.name] = value
    table: dict[str, ParamSpec] = dict(getattr(node, _SPECS_ATTR, {}))
    first = not table
    table.update({s.name: s for s in specs})
    setattr(node, _SPECS_ATTR, table)
    for spec in specs:
        node.declare_parameter(
            spec.name, _ros_value(spec, values[spec.name]), descriptor(spec), ignore_override=True
        )
    if first:
        pre, check = parameter_callbacks(table)
        node.add_pre_set_parameters_callback(pre)
        node.add_on_set_parameters_callback(check)
    return values


def parameter_callbacks(
    specs: dict[str, ParamSpec],
) -> tuple[
    Callable[[list[Parameter]], list[Parameter]],
    Callable[[list[Parameter]], SetParametersResult],
]:
    """The pre-set (int -> float) and on-set (validate) callbacks of a node's specs.

    ``specs`` is read at call time, so specs declared later are covered too.
    """

    def pre_set(params: list[Parameter]) -> list[Parameter]:
        out = []
        for p in params:
            spec = specs.get(p.name)
            if spec is not None and spec.kind == "float" and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            elif (
                spec is not None
                and spec.kind == "float_list"
                and p.type_ == Parameter.Type.INTEGER_ARRAY
            ):
                p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
            out.append(p)
        return out

    def on_set(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            spec = specs.get(p.name)
            if spec is None:
                continue
            try:
                spec.validate(_plain(p.value))
            except ParameterError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    return pre_set, on_set
