"""Robot parameters in physical units, the magneto-elastic number, and the discrete rod.

Lambda = M B A L^2 / (E I) with B = mu0 |H| (model.md). The bending stiffness is E I
(the reference text writes "EA/delta"; only EI/delta has the units of a bending
stiffness). Energies in joules are the dimensionless ones times ``E I n / L``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from amscr_ros.model.discretization import get_discretization, shape_points, smooth_shape_points
from amscr_ros.model.errors import ModelInputError, validate_choice, validate_int, validate_scalar
from amscr_ros.model.patterns import Pattern
from amscr_ros.params import spec_field, validate_fields

MU0 = 4e-7 * np.pi
"""Vacuum permeability (T m / A); the classical value, within 1e-9 of CODATA."""

DEFAULT_MAGNETIZATION_A_PER_M = 45479.64768
"""Magnetization of the shipped default robot (A/m), calibrated so that the ``paper``
discretization with n = 10 gives theta_max = 123 deg for the uniform pattern at 30 kA/m
(model.md). Reproduce with ``amscr calibrate --target-deg 123``; test/model/test_design.py
checks it."""

MAX_SEGMENTS = 20_000
"""Most segments of a rod. Beyond about this, double precision no longer carries the
continuation: the stiffness' condition grows as n^2 and the energy released along a snap's
first steps falls to round-off (measured: spurious branch changes at n = 100000, none at
40000). The discretizations have converged long before (5e-5 deg at n = 640)."""

MAX_LAMBDA = 1e6
"""Largest magneto-elastic number accepted (the solvers are tested to 1e7: the rod then
aligns with the field within boundary layers of width 1 / sqrt(Lambda))."""

MIN_MAGNETIZATION_A_PER_M = 1e-3
MIN_FIELD_A_PER_M = 1e-3
"""Below these (but above 0) a magnetization or field has no physical meaning; 0 does:
an unmagnetized rod, or the coils off (Lambda = 0, the rod stays straight)."""


def _zero_or_at_least(low: float, unit: str) -> Callable[[float], str | None]:
    def check(value: float) -> str | None:
        if value == 0.0 or value >= low:
            return None
        return f"must be 0 or at least {low:g} {unit}, got {value!r} {unit}"

    return check


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the rod and the working field (SI units).

    Each field's physically meaningful range is declared once (its spec, see
    :func:`amscr_ros.params.specs_of`): positive quantities that are divided by or raised
    to a power are refused at zero, subnormal or beyond their range, and the Lambda they
    give must be at most :data:`MAX_LAMBDA`.

    Attributes
    ----------
    youngs_modulus_pa : float
        E (Pa), 1 Pa .. 1e13 Pa; PDMS + 20 vol% NdFeB: about 3 MPa.
    width_m : float
        Cross-section size out of the bending plane (m), 0.1 um .. 1 m.
    thickness_m : float
        Cross-section size in the bending plane (m), 0.1 um .. 1 m.
    free_length_m : float
        Bending length L outside the clamp (m), 1 um .. 10 m.
    clamped_length_m : float
        Length held in the clamp (m), 0 .. 10 m; the sample is ``free + clamped`` long.
    magnetization_a_per_m : float
        Magnetization magnitude M (A/m): 0 (an unmagnetized rod: it never bends) or
        1e-3 .. 1e7 A/m (the strongest permanent magnets have about 1.1e6 A/m). Set
        through :meth:`with_lambda` it is whatever the given Lambda needs.
    field_a_per_m : float
        Working field |H| (A/m): 0 (coils off) or 1e-3 .. 1e8 A/m.
    """

    youngs_modulus_pa: float = spec_field(
        3.0e6, "Young's modulus E", unit="Pa", low=1.0, high=1e13
    )
    width_m: float = spec_field(
        3.0e-3, "cross-section out of the plane", unit="m", low=1e-7, high=1.0
    )
    thickness_m: float = spec_field(
        1.0e-3, "cross-section in the bending plane", unit="m", low=1e-7, high=1.0
    )
    free_length_m: float = spec_field(
        25.0e-3, "bending length outside the clamp", unit="m", low=1e-6, high=10.0
    )
    clamped_length_m: float = spec_field(
        5.0e-3, "length held in the clamp", unit="m", low=0.0, high=10.0
    )
    magnetization_a_per_m: float = spec_field(
        DEFAULT_MAGNETIZATION_A_PER_M,
        "magnetization magnitude M",
        unit="A/m",
        low=0.0,
        high=1e7,
        check=_zero_or_at_least(MIN_MAGNETIZATION_A_PER_M, "A/m"),
    )
    field_a_per_m: float = spec_field(
        30.0e3,
        "working field |H|",
        unit="A/m",
        low=0.0,
        high=1e8,
        check=_zero_or_at_least(MIN_FIELD_A_PER_M, "A/m"),
    )

    def __post_init__(self) -> None:
        validate_fields(self, error=ModelInputError)
        lam = self.lam
        if not lam <= MAX_LAMBDA:
            raise ModelInputError(
                f"these robot parameters give Lambda = M B A L^2 / (E I) = {lam:.4g}, above "
                f"the {MAX_LAMBDA:g} the solvers accept (E = {self.youngs_modulus_pa:g} Pa, "
                f"M = {self.magnetization_a_per_m:g} A/m, |H| = {self.field_a_per_m:g} A/m, "
                f"w x t = {self.width_m:g} x {self.thickness_m:g} m, "
                f"L = {self.free_length_m:g} m)"
            )

    @property
    def area_m2(self) -> float:
        """Cross-section area A (m^2)."""
        return self.width_m * self.thickness_m

    @property
    def second_moment_m4(self) -> float:
        """Second moment of area for in-plane bending, I = w t^3 / 12 (m^4)."""
        return self.width_m * self.thickness_m**3 / 12.0

    @property
    def bending_stiffness_n_m2(self) -> float:
        """E I (N m^2)."""
        return self.youngs_modulus_pa * self.second_moment_m4

    @property
    def flux_density_t(self) -> float:
        """B = mu0 |H| (T)."""
        return MU0 * self.field_a_per_m

    @property
    def lam(self) -> float:
        """Magneto-elastic number Lambda = M B A L^2 / (E I) (dimensionless)."""
        return (
            self.magnetization_a_per_m
            * self.flux_density_t
            * self.area_m2
            * self.free_length_m**2
            / self.bending_stiffness_n_m2
        )

    def lambda_at(self, field_a_per_m: float) -> float:
        """Lambda at another field magnitude (A/m): Lambda is proportional to |H|."""
        return self.lam_per_field * float(field_a_per_m)

    @property
    def lam_per_field(self) -> float:
        """D Lambda / d|H| (m/A)."""
        return (
            self.magnetization_a_per_m
            * MU0
            * self.area_m2
            * self.free_length_m**2
            / self.bending_stiffness_n_m2
        )

    def with_lambda(self, lam: float) -> RobotParams:
        """The same robot with M chosen so that Lambda = ``lam`` (0 .. 1e6) at the working field.

        Lambda is what is given, and what is checked; the magnetization it implies is
        bookkeeping then, and may lie outside the range a given M must be in (a Lambda of
        1e4 at the default geometry means M = 1.06e8 A/m).
        """
        lam = validate_scalar("lambda", lam, low=0.0, high=MAX_LAMBDA)
        per_magnetization = (
            self.flux_density_t
            * self.area_m2
            * self.free_length_m**2
            / self.bending_stiffness_n_m2
        )
        if per_magnetization == 0.0:
            raise ModelInputError(
                "field_a_per_m must be > 0 to set lambda through the magnetization"
            )
        out = replace(self, magnetization_a_per_m=0.0)
        object.__setattr__(out, "magnetization_a_per_m", lam / per_magnetization)
        return out

    def energy_scale_j(self, n: int) -> float:
        """EI / delta = E I n / L (J): converts dimensionless energies to joules."""
        return self.bending_stiffness_n_m2 * n / self.free_length_m


@dataclass(frozen=True)
class Robot:
    """A robot as the solvers see it: parameters, pattern, and discretization.

    Parameters
    ----------
    params : RobotParams
        Physical parameters (give ``lam`` to override Lambda directly).
    pattern : Pattern
        Magnetization pattern psi(s).
    n : int
        Number of segments (1 .. 20000, :data:`MAX_SEGMENTS`).
    discretization : str
        ``paper`` or ``trapezoid`` (see :mod:`amscr_ros.model.discretization`).
    name : str
        Label used in reports.
    """

    params: RobotParams = field(default_factory=RobotParams)
    pattern: Pattern = field(default_factory=Pattern)
    n: int = 10
    discretization: str = "paper"
    name: str = "robot"

    def __post_init__(self) -> None:
        validate_int("n (segments)", self.n, low=1, high=MAX_SEGMENTS)
        get_discretization(self.discretization)
        if not isinstance(self.pattern, Pattern):
            raise TypeError("pattern must be a Pattern")

    @classmethod
    def from_lambda(cls, lam: float, **kw: Any) -> Robot:
        """A robot of the default geometry whose Lambda at the working field is ``lam``."""
        params: RobotParams = kw.pop("params", RobotParams())
        return cls(params=params.with_lambda(lam), **kw)

    @property
    def lam(self) -> float:
        """Lambda at the working field."""
        return self.params.lam

    @cached_property
    def s_nodes(self) -> NDArray[np.float64]:
        """(n,) normalized arc length where each angle lives."""
        return get_discretization(self.discretization).nodes(self.n)

    @cached_property
    def weights(self) -> NDArray[np.float64]:
        """(n,) quadrature weights w_i of the magnetic term."""
        return get_discretization(self.discretization).weights(self.n)

    @cached_property
    def psi(self) -> NDArray[np.float64]:
        """(n,) magnetization angles psi_i (rad)."""
        return np.asarray(self.pattern(self.s_nodes), dtype=np.float64)

    def shape(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """(..., n + 1, 2) centreline points (m) of the angles ``theta`` (..., n)."""
        return shape_points(theta, self.params.free_length_m, self.discretization)

    def smooth_shape(
        self, theta: NDArray[np.float64], *, samples: int = 201
    ) -> NDArray[np.float64]:
        """(..., samples, 2) corner-free centreline (m) for drawing, tip tangent theta_n."""
        return smooth_shape_points(
            theta, self.params.free_length_m, self.discretization, samples=samples
        )

    def with_(self, **changes: object) -> Robot:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return replace(self, **changes)  # type: ignore[arg-type]

    def describe(self) -> str:
        """One-line summary with units."""
        return (
            f"{self.name}: {self.pattern.describe()}, n = {self.n} ({self.discretization}), "
            f"Lambda = {self.lam:.4g}, M = {self.params.magnetization_a_per_m:.5g} A/m, "
            f"|H| = {self.params.field_a_per_m:.5g} A/m"
        )


def robot_with_lambda(robot: Robot, lam: float) -> Robot:
    """``robot`` with its magnetization changed so that Lambda = ``lam``."""
    return robot.with_(params=robot.params.with_lambda(lam))


__all__ = [
    "MU0",
    "DEFAULT_MAGNETIZATION_A_PER_M",
    "RobotParams",
    "Robot",
    "robot_with_lambda",
    "validate_choice",
]
