"""The parameters a fit can estimate: a registry, their units, bounds and meaning.

Every parameter has a name (the one ``--free`` and the JSON use), a unit at the edges
(degrees for angles, as the rest of the command line) and an internal value in SI / rad.
:data:`PARAMETERS` is the registry (no if-chains elsewhere); :class:`FitPoint` holds one
value of each, and :func:`initial_point` reads them from a robot.

Conventions (issue 10):

``lambda``
    The magneto-elastic number Lambda = M B A L^2 / (E I) at the robot's working field,
    with B from the field as the rig *records* it times the fitted gains: a gain common
    to both axes is the same as a larger Lambda (Lambda is proportional to M |H|), so
    the tip angles identify only their product (docs/fit.md). Reported also as M (A/m).
``psi_tip_deg``
    Tip magnetization angle of the robot's pattern (not for ``uniform`` or ``custom``).
``field_offset_deg``
    True field direction minus the recorded one (a rotation of the coil frame against
    the robot's), deg.
``camera_offset_deg``
    Measured tip angle minus the true one (a camera rolled against the rig frame), deg.
``gain_x``, ``gain_y``
    True field over recorded field along the rig's x and y axes (1 = calibrated); the
    true field is ``Rz(field_offset) diag(gain_x, gain_y) H_recorded``. With ``lambda``
    free, one axis must stay the reference (see above).
``delay_s``
    Measurement time minus field time, s: the camera and tracker's latency against the
    field's stamps (the robot at frame time t shows the field of t - delay_s).
``n``
    Number of segments of the discretization (an integer: profiled, not differentiated).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, fields, replace
from types import MappingProxyType
from typing import TYPE_CHECKING

from amscr_ros.fit.errors import FitInputError

if TYPE_CHECKING:  # the model is imported where it is used (the command line's --help)
    from amscr_ros.model import Robot

DEG = math.pi / 180.0


@dataclass(frozen=True)
class FitPoint:
    """One value of every fit parameter, in internal units (SI, rad).

    Attributes
    ----------
    lam : float
        Magneto-elastic number at the working field.
    psi_tip_rad : float
        Tip magnetization angle of the pattern (ignored by ``uniform`` and ``custom``).
    field_offset_rad : float
        True minus recorded field direction.
    camera_offset_rad : float
        Measured minus true tip angle.
    gain_x, gain_y : float
        True over recorded field along x and y.
    delay_s : float
        Measurement time minus field time.
    n : int
        Number of segments.
    """

    lam: float
    psi_tip_rad: float = 0.0
    field_offset_rad: float = 0.0
    camera_offset_rad: float = 0.0
    gain_x: float = 1.0
    gain_y: float = 1.0
    delay_s: float = 0.0
    n: int = 10

    def with_values(self, values: Mapping[str, float]) -> FitPoint:
        """A copy with some parameters (by registry name, internal units) changed."""
        changes: dict[str, float | int] = {}
        for name, value in values.items():
            spec = PARAMETERS[name]
            changes[spec.attribute] = int(round(value)) if spec.integer else float(value)
        return replace(self, **changes)  # type: ignore[arg-type]

    def value(self, name: str) -> float:
        """The value of the registry parameter ``name`` (internal units)."""
        return float(getattr(self, PARAMETERS[name].attribute))

    def as_dict(self) -> dict[str, float]:
        """Every parameter by registry name, in display units (deg for angles)."""
        return {name: spec.to_display(self.value(name)) for name, spec in PARAMETERS.items()}


_ATTRIBUTES = {f.name for f in fields(FitPoint)}


def _reason_psi_tip(robot: Robot) -> str | None:
    from amscr_ros.model.patterns import PATTERN_SHAPES

    name = robot.pattern.name
    if name not in PATTERN_SHAPES or name == "uniform":
        return (
            f"the robot's pattern {name!r} has no tip angle "
            "(psi_tip applies to linear, square, exponential and sinusoidal patterns)"
        )
    return None


@dataclass(frozen=True)
class FitParameter:
    """One parameter of the registry.

    Attributes
    ----------
    name : str
        Its name on the command line and in the JSON (``lambda``, ``psi_tip_deg`` ...).
    attribute : str
        The :class:`FitPoint` field that holds it.
    unit : str
        Display unit (``deg``, ``s`` or empty).
    scale : float
        Display value = internal value / ``scale`` (``DEG`` for angles).
    owner : str
        What it describes: ``robot``, ``rig`` (coil calibration) or ``camera``.
    description : str
        One line for humans.
    low, high : float
        Bounds of the internal value during the fit.
    typical : float
        Typical change (internal units), the solver's scale of the variable.
    integer : bool
        Profiled over whole numbers instead of differentiated.
    applies : callable, optional
        ``applies(robot)`` -> None, or the reason the parameter does not exist for it.
    """

    name: str
    attribute: str
    unit: str
    scale: float
    owner: str
    description: str
    low: float
    high: float
    typical: float
    integer: bool = False
    applies: Callable[[Robot], str | None] | None = None

    def to_display(self, value: float) -> float:
        """Internal -> display units."""
        return float(value) / self.scale

    def from_display(self, value: float) -> float:
        """Display -> internal units."""
        return float(value) * self.scale

    def reason_not_applicable(self, robot: Robot) -> str | None:
        """None if the parameter exists for ``robot``, else why not."""
        return None if self.applies is None else self.applies(robot)


_REGISTRY: tuple[FitParameter, ...] = (
    FitParameter(
        "lambda",
        "lam",
        "",
        1.0,
        "robot",
        "magneto-elastic number at the working field (also reported as M, A/m)",
        1e-6,
        1e6,
        0.01,
    ),
    FitParameter(
        "psi_tip_deg",
        "psi_tip_rad",
        "deg",
        DEG,
        "robot",
        "tip magnetization angle of the robot's pattern",
        -4.0 * math.pi,
        4.0 * math.pi,
        DEG,
        applies=_reason_psi_tip,
    ),
    FitParameter(
        "field_offset_deg",
        "field_offset_rad",
        "deg",
        DEG,
        "rig",
        "true field direction minus the recorded one",
        -math.pi,
        math.pi,
        DEG,
    ),
    FitParameter(
        "camera_offset_deg",
        "camera_offset_rad",
        "deg",
        DEG,
        "camera",
        "measured tip angle minus the true one",
        -math.pi,
        math.pi,
        DEG,
    ),
    FitParameter(
        "gain_x",
        "gain_x",
        "",
        1.0,
        "rig",
        "true over recorded field along the rig's x axis",
        0.2,
        5.0,
        0.01,
    ),
    FitParameter(
        "gain_y",
        "gain_y",
        "",
        1.0,
        "rig",
        "true over recorded field along the rig's y axis",
        0.2,
        5.0,
        0.01,
    ),
    FitParameter(
        "delay_s",
        "delay_s",
        "s",
        1.0,
        "camera",
        "measurement time minus field time (camera and tracker latency)",
        -1.0,
        1.0,
        0.005,
    ),
    FitParameter(
        "n",
        "n",
        "",
        1.0,
        "robot",
        "number of segments of the discretization (profiled over whole numbers)",
        1,
        2000,
        1.0,
        integer=True,
    ),
)

PARAMETERS: Mapping[str, FitParameter] = MappingProxyType({p.name: p for p in _REGISTRY})
"""Every fit parameter by name, in the order of the reports."""

CONTINUOUS: tuple[str, ...] = tuple(p.name for p in _REGISTRY if not p.integer)
"""The differentiable parameters, in the column order of the forward model's Jacobian."""

DEFAULT_FREE: tuple[str, ...] = (
    "lambda",
    "psi_tip_deg",
    "field_offset_deg",
    "camera_offset_deg",
    "delay_s",
)
"""What a fit estimates unless told otherwise (``psi_tip_deg`` only where it applies)."""

assert all(p.attribute in _ATTRIBUTES for p in _REGISTRY)


def initial_point(robot: Robot) -> FitPoint:
    """The configured robot as a :class:`FitPoint`: its Lambda, psi_tip and n, no rig errors."""
    return FitPoint(lam=float(robot.lam), psi_tip_rad=float(robot.pattern.tip_rad), n=robot.n)


def resolve_free(
    names: Iterable[str] | None, robot: Robot
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Validate the names of the free parameters.

    Parameters
    ----------
    names : iterable of str or None
        Names from :data:`PARAMETERS`; None for :data:`DEFAULT_FREE`.
    robot : Robot
        The robot fitted (``psi_tip_deg`` needs a pattern with a tip angle).

    Returns
    -------
    free : tuple of str
        The free parameters, in registry order.
    notes : tuple of str
        Defaults left out because they do not apply to this robot.

    Raises
    ------
    FitInputError
        An unknown name, a parameter that does not apply to the robot when named
        explicitly, no free parameter, or ``lambda`` with both gains (not separable).
    """
    notes: list[str] = []
    if names is None:
        chosen = []
        for name in DEFAULT_FREE:
            why = PARAMETERS[name].reason_not_applicable(robot)
            if why is None:
                chosen.append(name)
            else:
                notes.append(f"{name} is not fitted: {why}")
    else:
        chosen = list(dict.fromkeys(names))
        unknown = [n for n in chosen if n not in PARAMETERS]
        if unknown:
            raise FitInputError(
                f"unknown parameter(s) {', '.join(repr(n) for n in unknown)} for --free; "
                f"known: {', '.join(PARAMETERS)}"
            )
        for name in chosen:
            why = PARAMETERS[name].reason_not_applicable(robot)
            if why is not None:
                raise FitInputError(f"--free {name}: {why}")
        if not chosen:
            raise FitInputError(
                "--free needs at least one parameter; known: " + ", ".join(PARAMETERS)
            )
    if {"lambda", "gain_x", "gain_y"} <= set(chosen):
        raise FitInputError(
            "--free lambda, gain_x and gain_y together are not separable: the tip angles "
            "depend on M |H| only, so a gain common to both axes is a larger lambda; free "
            "one gain (the other axis is the reference) or fix lambda"
        )
    order = list(PARAMETERS)
    return tuple(sorted(chosen, key=order.index)), tuple(notes)


def resolve_fixed(
    items: Iterable[tuple[str, float]], free: Iterable[str], robot: Robot
) -> dict[str, float]:
    """Validate parameters held at given values (display units) -> internal values.

    Raises
    ------
    FitInputError
        An unknown name, a name that is also free, a parameter that does not apply to the
        robot, or a value outside the parameter's bounds.
    """
    out: dict[str, float] = {}
    free_set = set(free)
    for name, value in items:
        spec = PARAMETERS.get(name)
        if spec is None:
            raise FitInputError(
                f"--set: unknown parameter {name!r}; known: {', '.join(PARAMETERS)}"
            )
        if name in free_set:
            raise FitInputError(f"--set {name}: the parameter is also free (--free); choose one")
        why = spec.reason_not_applicable(robot)
        if why is not None:
            raise FitInputError(f"--set {name}: {why}")
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            raise FitInputError(f"--set {name}: the value must be a finite number, got {value!r}")
        internal = spec.from_display(float(value))
        if not spec.low <= internal <= spec.high:
            raise FitInputError(
                f"--set {name}={value:g}: allowed range [{spec.to_display(spec.low):g}, "
                f"{spec.to_display(spec.high):g}] {spec.unit}".rstrip()
            )
        out[name] = internal
    return out


__all__ = [
    "CONTINUOUS",
    "DEFAULT_FREE",
    "FitParameter",
    "FitPoint",
    "PARAMETERS",
    "initial_point",
    "resolve_fixed",
    "resolve_free",
]
