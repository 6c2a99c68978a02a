"""Robot parameters in physical units, the magneto-elastic number, and the discrete rod.

Lambda = M B A L^2 / (E I) with B = mu0 |H| (model.md). The bending stiffness is E I
(the reference text writes "EA/delta"; only EI/delta has the units of a bending
stiffness). Energies in joules are the dimensionless ones times ``E I n / L``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from amscr_ros.model.discretization import get_discretization, shape_points, smooth_shape_points
from amscr_ros.model.errors import ModelInputError, validate_choice, validate_int, validate_scalar
from amscr_ros.model.patterns import Pattern

MU0 = 4e-7 * np.pi
"""Vacuum permeability (T m / A); the classical value, within 1e-9 of CODATA."""

DEFAULT_MAGNETIZATION_A_PER_M = 45479.64768
"""Magnetization of the shipped default robot (A/m), calibrated so that the ``paper``
discretization with n = 10 gives theta_max = 123 deg for the uniform pattern at 30 kA/m
(model.md). Reproduce with ``amscr calibrate --target-deg 123``; test/model/test_design.py
checks it."""

MAX_SEGMENTS = 100_000


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the rod and the working field (SI units).

    Attributes
    ----------
    youngs_modulus_pa : float
        E (Pa); PDMS + 20 vol% NdFeB: about 3 MPa.
    width_m : float
        Cross-section size out of the bending plane (m).
    thickness_m : float
        Cross-section size in the bending plane (m).
    free_length_m : float
        Bending length L outside the clamp (m).
    clamped_length_m : float
        Length held in the clamp (m); the sample is ``free + clamped`` long.
    magnetization_a_per_m : float
        Magnetization magnitude M (A/m).
    field_a_per_m : float
        Working field |H| (A/m).
    """

    youngs_modulus_pa: float = 3.0e6
    width_m: float = 3.0e-3
    thickness_m: float = 1.0e-3
    free_length_m: float = 25.0e-3
    clamped_length_m: float = 5.0e-3
    magnetization_a_per_m: float = DEFAULT_MAGNETIZATION_A_PER_M
    field_a_per_m: float = 30.0e3

    def __post_init__(self) -> None:
        validate_scalar(
            "youngs_modulus_pa",
            self.youngs_modulus_pa,
            low=0.0,
            low_open=True,
            high=1e13,
            unit="Pa",
        )
        for name in ("width_m", "thickness_m", "free_length_m"):
            validate_scalar(
                name, getattr(self, name), low=0.0, low_open=True, high=100.0, unit="m"
            )
        validate_scalar("clamped_length_m", self.clamped_length_m, low=0.0, high=100.0, unit="m")
        validate_scalar(
            "magnetization_a_per_m", self.magnetization_a_per_m, low=0.0, high=1e8, unit="A/m"
        )
        validate_scalar("field_a_per_m", self.field_a_per_m, low=0.0, high=1e8, unit="A/m")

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
        """The same robot with M chosen so that Lambda = ``lam`` at the working field."""
        lam = validate_scalar("lambda", lam, low=0.0, high=1e12)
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
        return replace(self, magnetization_a_per_m=lam / per_magnetization)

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
        Number of segments (1 .. 100000).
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
