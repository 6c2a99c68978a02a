"""Parameter specs: each parameter's type, range and meaning written once.

A :class:`ParamSpec` says what a parameter is (name, default, description, unit) and
what it may be (type, bounds, choices, an extra rule). The same spec

- validates a value (:meth:`ParamSpec.validate`: one-line :class:`ParameterError`
  naming the parameter, the allowed range and what was given; ints are accepted for
  float parameters and returned as floats; no silent clamp);
- is the metadata of a dataclass field (:func:`spec_field`, :func:`specs_of`,
  :func:`validate_fields`), so an options dataclass such as
  :class:`amscr_ros.vision.tip.TrackerOptions` validates itself with the ranges that a
  node publishes;
- becomes a ROS ``ParameterDescriptor`` with its range in
  :mod:`amscr_ros.nodes.params` (the only place that knows ROS), which also validates
  overrides at start-up and changes at run time with :meth:`ParamSpec.validate`.

This module knows nothing of ROS. Example::

    RATE = ParamSpec("rate_hz", 200.0, "driver step rate", unit="Hz", low=1.0, high=2000.0,
                     read_only=False)
    RATE.validate(500)      # -> 500.0
    RATE.validate(5000.0)   # ParameterError: parameter rate_hz must be in [1, 2000] Hz, ...

Kinds
-----
``"bool"``, ``"int"``, ``"float"``, ``"str"``, ``"str_list"`` (a list of strings),
``"float_list"``; inferred from the default unless given (a spec whose default is only
known at run time, e.g. from a robot file, names its kind and is completed with
:func:`replace_spec`).
"""

from __future__ import annotations

import array
import dataclasses
import difflib
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from amscr_ros.errors import InputError
from amscr_ros.validation import (
    SMALLEST_NORMAL,
    range_text,
    validate_int,
    validate_positive,
    validate_scalar,
)

__all__ = [
    "KINDS",
    "ParamSpec",
    "ParameterError",
    "config_check",
    "markdown_table",
    "nearest_name",
    "replace_spec",
    "spec_field",
    "specs_of",
    "unknown_name_message",
    "validate_fields",
    "validate_values",
]

Kind = Literal["bool", "int", "float", "str", "str_list", "float_list"]
KINDS: tuple[str, ...] = ("bool", "int", "float", "str", "str_list", "float_list")
SPEC_KEY = "amscr_spec"
"""Key of the :class:`ParamSpec` in a dataclass field's metadata."""


class ParameterError(InputError):
    """A parameter value is invalid or a parameter name unknown; the message names it."""


def _kind_of(value: Any) -> Kind | None:
    if isinstance(value, (bool, np.bool_)):
        return "bool"
    if isinstance(value, (int, np.integer)):
        return "int"
    if isinstance(value, (float, np.floating)):
        return "float"
    if isinstance(value, str):
        return "str"
    if isinstance(value, (list, tuple)) and value:
        if all(isinstance(v, str) for v in value):
            return "str_list"
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return "float_list"
    return None


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default, meaning and the values it may take.

    Parameters
    ----------
    name : str
        The parameter's name (for a dataclass field: filled in by :func:`specs_of`).
    default : object
        Its value when nobody sets it; validated when the spec is made (unless None:
        a default only known at run time, see :func:`replace_spec`).
    description : str
        What it is, for humans (ROS descriptors, docs, error messages).
    unit : str
        Unit of a number ("Hz", "s", "mm"), appended to the numbers in messages.
    low, high : float or int, optional
        Bounds of a number (inclusive unless ``low_open`` / ``high_open``); None: none.
    low_open, high_open : bool
        Exclude the bound itself.
    choices : sequence of str, optional
        The allowed values of a string.
    read_only : bool
        Set at start only (structure); False: may change while running (tuning).
    kind : {"bool", "int", "float", "str", "str_list", "float_list"}, optional
        The type; default: inferred from ``default``.
    allow_inf : bool
        A float may be +-infinity (e.g. "no time-out"); NaN never.
    optional : bool
        None is a valid value (dataclass options only: ROS parameters have no None).
    nonempty : bool
        A string or list must not be empty.
    check : callable, optional
        An extra rule ``check(value) -> str | None`` run after the type and range
        checks; it returns why the value is refused (completing "parameter NAME ...")
        or None.
    """

    name: str
    default: Any
    description: str
    unit: str = dataclasses.field(default="", kw_only=True)
    low: float | None = dataclasses.field(default=None, kw_only=True)
    high: float | None = dataclasses.field(default=None, kw_only=True)
    low_open: bool = dataclasses.field(default=False, kw_only=True)
    high_open: bool = dataclasses.field(default=False, kw_only=True)
    choices: tuple[str, ...] | None = dataclasses.field(default=None, kw_only=True)
    read_only: bool = dataclasses.field(default=True, kw_only=True)
    kind: Kind | None = dataclasses.field(default=None, kw_only=True)
    allow_inf: bool = dataclasses.field(default=False, kw_only=True)
    optional: bool = dataclasses.field(default=False, kw_only=True)
    nonempty: bool = dataclasses.field(default=False, kw_only=True)
    check: Callable[[Any], str | None] | None = dataclasses.field(
        default=None, kw_only=True, compare=False
    )

    def __post_init__(self) -> None:
        kind = self.kind if self.kind is not None else _kind_of(self.default)
        if kind is None:
            raise TypeError(
                f"ParamSpec {self.name!r}: cannot infer the kind of default "
                f"{self.default!r}; give kind= one of {', '.join(KINDS)}"
            )
        if kind not in KINDS:
            raise TypeError(f"ParamSpec {self.name!r}: kind {kind!r} not one of {KINDS}")
        object.__setattr__(self, "kind", kind)
        if self.choices is not None:
            object.__setattr__(self, "choices", tuple(self.choices))
        if self.default is not None:  # a spec whose own default is refused is a bug
            label = f"default of parameter {self.name or '(unnamed)'}"
            object.__setattr__(
                self, "default", self.validate(self.default, label=label, error=TypeError)
            )

    # -- describing -------------------------------------------------------------------
    @property
    def is_number(self) -> bool:
        return self.kind in ("int", "float")

    def allowed(self) -> str:
        """The allowed values in words: ``"[1, 2000] Hz"``, ``"one of none, zstd"``, ..."""
        unit = f" {self.unit}" if self.unit else ""
        if self.kind in ("float", "float_list"):
            text = range_text(
                self.low, self.high, self.low_open, self.high_open, allow_inf=self.allow_inf
            )
            return text + unit if self.kind == "float" else f"a list of numbers in {text}{unit}"
        if self.kind == "int":
            return range_text(self.low, self.high, self.low_open, self.high_open) + unit
        if self.kind == "bool":
            return "true or false"
        if self.choices is not None:
            return "one of " + ", ".join(self.choices)
        if self.kind == "str":
            return "a non-empty string" if self.nonempty else "a string"
        return "a non-empty list of strings" if self.nonempty else "a list of strings"

    def describe(self) -> str:
        """One line for humans: description, allowed values, default, read-only or not."""
        default = "" if self.default is None else f"; default {_show(self.default)}"
        mode = "read-only" if self.read_only else "may change at run time"
        return f"{self.description} ({self.allowed()}{default}; {mode})"

    # -- validating -------------------------------------------------------------------
    def validate(
        self, value: Any, *, label: str | None = None, error: type[Exception] = ParameterError
    ) -> Any:
        """Return ``value`` checked and normalized (float for float kinds), or raise.

        Parameters
        ----------
        value : object
            The value to check.
        label : str, optional
            How the message names the value; default ``"parameter <name>"``.
        error : type
            The exception to raise (:class:`ParameterError` unless a caller's subsystem
            has its own :class:`~amscr_ros.errors.InputError` subclass).

        Raises
        ------
        error
            One line: ``parameter rate_hz must be in [1, 2000] Hz, got 5000 Hz``.
        """
        what = label if label is not None else f"parameter {self.name}"
        if value is None and self.optional:
            return None
        out = self._typed(value, what, error)
        if self.check is not None:
            why = self.check(out)
            if why:
                raise error(f"{what} {why}")
        return out

    def _number(self, what: str, value: Any, error: type[Exception]) -> float:
        x = validate_scalar(
            what,
            value,
            low=self.low,
            high=self.high,
            low_open=self.low_open,
            high_open=self.high_open,
            allow_inf=self.allow_inf,
            unit=self.unit,
            error=error,  # type: ignore[arg-type]
        )
        if self.low == 0.0 and self.low_open and x < SMALLEST_NORMAL:
            # a positive quantity: a subnormal is no meaningful value (and divides badly)
            validate_positive(what, x, unit=self.unit, error=error)  # type: ignore[arg-type]
        return x

    def _typed(self, value: Any, what: str, error: type[Exception]) -> Any:
        kind = self.kind
        if kind == "float":
            return self._number(what, value, error)
        if kind == "int":
            low = None if self.low is None else int(math.ceil(self.low + self.low_open))
            high = None if self.high is None else int(math.floor(self.high - self.high_open))
            return validate_int(what, value, low=low, high=high, error=error)  # type: ignore[arg-type]
        if kind == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise error(f"{what} must be true or false, got {_show(value)}")
            return bool(value)
        if kind == "str":
            if not isinstance(value, str):
                raise error(f"{what} must be {self.allowed()}, got {_show(value)}")
            if self.choices is not None and value not in self.choices:
                hint = nearest_name(value, self.choices)
                near = f" (did you mean {hint!r}?)" if hint else ""
                raise error(f"{what} must be {self.allowed()}, got {value!r}{near}")
            if self.nonempty and not value.strip():
                raise error(f"{what} must be a non-empty string, got {value!r}")
            return value
        items = list(value) if isinstance(value, (list, tuple, array.array)) else None
        if items is None:
            raise error(f"{what} must be {self.allowed()}, got {_show(value)}")
        if self.nonempty and not items:
            raise error(f"{what} must be a non-empty list")
        if kind == "str_list":
            for i, v in enumerate(items):
                if not isinstance(v, str):
                    raise error(f"{what}[{i}] must be a string, got {_show(v)}")
                if self.choices is not None and v not in self.choices:
                    raise error(f"{what}[{i}] must be {self.allowed()}, got {v!r}")
            return items
        return [self._number(f"{what}[{i}]", v, error) for i, v in enumerate(items)]


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)


# --------------------------------------------------------------------------- collections
def nearest_name(name: str, known: Iterable[str]) -> str | None:
    """The known name closest to ``name`` (difflib), or None when nothing is close."""
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return close[0] if close else None


def unknown_name_message(name: str, known: Iterable[str], *, what: str = "parameter") -> str:
    """``unknown parameter 'x'; did you mean 'y'? (known: a, b, c)`` in one line."""
    names = sorted(known)
    hint = nearest_name(name, names)
    near = f"; did you mean {hint!r}?" if hint else ""
    return f"unknown {what} {name!r}{near} (known: {', '.join(names)})"


def validate_values(
    specs: Sequence[ParamSpec],
    values: Mapping[str, Any],
    *,
    error: type[Exception] = ParameterError,
) -> dict[str, Any]:
    """Every spec's value: from ``values`` (validated) or its default.

    Unknown names in ``values`` are refused with the nearest known name.
    """
    by_name = {s.name: s for s in specs}
    for name in values:
        if name not in by_name:
            raise error(unknown_name_message(name, by_name))
    return {
        s.name: s.validate(values[s.name], error=error) if s.name in values else s.default
        for s in specs
    }


def replace_spec(specs: Sequence[ParamSpec], name: str, **changes: Any) -> tuple[ParamSpec, ...]:
    """``specs`` with the one named ``name`` changed (e.g. a default known at run time)."""
    if name not in {s.name for s in specs}:
        raise KeyError(unknown_name_message(name, [s.name for s in specs]))
    return tuple(dataclasses.replace(s, **changes) if s.name == name else s for s in specs)


def config_check(folder: str, what: str) -> Callable[[Any], str | None]:
    """A :class:`ParamSpec` ``check``: the value names a configuration file.

    By the one name-or-path rule of :func:`amscr_ros.config_paths.resolve_config` (a bare
    name is ``config/<folder>/<name>.yaml``, anything else a path); an empty value passes
    (it means "the default" where a spec allows it). So a node refuses a scene, robot or
    experiment that does not exist at start, with the known names, even where the file
    is only read later (the coil driver's scene, at configure).
    """
    from amscr_ros.config_paths import resolve_config

    def check(value: Any) -> str | None:
        if not value:
            return None
        try:
            resolve_config(folder, value, what=what)
        except InputError as err:
            return f"names no {what}: {err}"
        return None

    return check


# --------------------------------------------------------------------------- dataclasses
def spec_field(default: Any, description: str, **spec: Any) -> Any:
    """A dataclass field whose metadata carries a :class:`ParamSpec` (name from the field).

    ``spec`` takes the keyword options of :class:`ParamSpec` (``unit``, ``low``, ...).
    Use :func:`validate_fields` in ``__post_init__`` and :func:`specs_of` to list them::

        @dataclass(frozen=True)
        class Options:
            step_mm: float = spec_field(1.0, "marching step", unit="mm", low=0.1, high=5.0)

            def __post_init__(self) -> None:
                validate_fields(self, error=OptionsError)
    """
    made = ParamSpec("", default, description, **spec)
    return dataclasses.field(default=made.default, metadata={SPEC_KEY: made})


def specs_of(cls: Any) -> tuple[ParamSpec, ...]:
    """The :class:`ParamSpec` of each field of a dataclass made with :func:`spec_field`.

    In field order, each named after its field and validated against its default.
    """
    out = []
    for f in dataclasses.fields(cls):
        spec = f.metadata.get(SPEC_KEY)
        if spec is not None:
            out.append(dataclasses.replace(spec, name=f.name))
    return tuple(out)


def validate_fields(obj: Any, *, error: type[Exception] = ParameterError) -> None:
    """Validate and normalize every spec'd field of the dataclass instance ``obj``.

    For ``__post_init__`` of a (frozen) dataclass: the messages name
    ``<ClassName>.<field>``; ints given for float fields are stored as floats.
    """
    cls_name = type(obj).__name__
    for spec in specs_of(type(obj)):
        value = spec.validate(
            getattr(obj, spec.name), label=f"{cls_name}.{spec.name}", error=error
        )
        object.__setattr__(obj, spec.name, value)


def markdown_table(specs: Sequence[ParamSpec]) -> list[str]:
    """The specs as a Markdown table (parameter, default, allowed, run time, meaning)."""
    rows = [
        "| parameter | default | allowed | at run time | meaning |",
        "|---|---|---|---|---|",
    ]
    for spec in specs:
        default = "(see meaning)" if spec.default is None else _show(spec.default)
        if isinstance(spec.default, float):
            default = repr(spec.default)  # 20.0: a double, as a params file must write it
        elif isinstance(spec.default, list):
            default = f"{len(spec.default)} names" if spec.default else "[]"
        elif isinstance(spec.default, str):
            default = f'"{spec.default}"'
        allowed = spec.allowed().replace("|", "\\|")
        mode = "read-only" if spec.read_only else "yes"
        meaning = spec.description.replace("|", "\\|")
        rows.append(f"| `{spec.name}` | {default} | {allowed} | {mode} | {meaning} |")
    return rows
