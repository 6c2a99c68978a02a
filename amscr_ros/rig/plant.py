"""The simulated robot of the rig: a field vector in, the robot's true posture out.

:class:`RobotPlant` wraps :class:`amscr_ros.model.response.BranchFollower` (the
quasi-static robot with hysteresis and snapping). It is ideal unless the scene names
``robot`` effects; each effect registered here changes one thing and an effect that the
scene does not name is not built::

    robot file -> [true_discretization] (n, discretization of the "true" robot)
               -> [psi_spread]          (fabrication spread of psi, per segment)
               -> [field_nonuniformity] (|H| varies linearly along the rod)
               -> BranchFollower        (equilibrium branch, snaps)
               -> [relaxation]          (first-order lag of the posture)  -> PlantState

The effects are applied in this fixed order whatever the order in the scene file
(:data:`PLANT_EFFECT_ORDER`).

Field vector -> model field
---------------------------
:meth:`RobotPlant.update` takes the field the robot really sees (A/m, shape (3,), e.g.
``K_true @ I``). Its in-plane part gives the magnitude and direction
(:func:`amscr_ros.rig.coils.field_magnitude_direction`, model.md convention
``H = |H| (-sin phi, cos phi, 0)``); the direction is unwrapped to the 2 pi branch
nearest the previous direction, so a sweep through +-180 deg continues smoothly and
never jumps by 2 pi (a zero field keeps the previous direction). The out-of-plane
component ``H_z`` is ignored: the model is planar (a robot magnetized in its plane
feels no in-plane torque from H_z, and the clamp resists out-of-plane bending).

Time
----
``t`` (s) only matters with ``relaxation``; a time before the previous update counts as
no time elapsed (simulated time never goes back, as in the coil backend).

This module imports numpy and the model only (no ROS).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.model.discretization import DISCRETIZATIONS, get_discretization
from amscr_ros.model.response import BranchFollower
from amscr_ros.model.robot import MAX_SEGMENTS, Robot, RobotParams
from amscr_ros.rig.coils import field_magnitude_direction
from amscr_ros.rig.errors import RigInputError, SceneError, validate_array, validate_time
from amscr_ros.rig.scene import Scene, check_number, check_parameter, register_effect

__all__ = [
    "PLANT_EFFECT_ORDER",
    "FieldNonuniformity",
    "PlantRod",
    "PlantState",
    "PsiSpread",
    "Relaxation",
    "RobotPlant",
    "TrueDiscretization",
]

FloatArray = NDArray[np.float64]

PLANT_EFFECT_ORDER: tuple[str, ...] = (
    "true_discretization",
    "psi_spread",
    "field_nonuniformity",
    "relaxation",
)
"""The order in which the robot effects are applied (the rod first, then its dynamics)."""

PSI_SPREAD_STREAM = "plant"
"""Name of the scene's random stream that draws the psi spread (:meth:`Scene.rng`)."""


# ------------------------------------------------------------------------------- rod
@dataclass(frozen=True, eq=False)
class PlantRod:
    """The rod the plant simulates: a :class:`Robot` with its own psi and weights.

    It offers what :class:`BranchFollower` reads of a robot (``n``, ``params``, ``psi``,
    ``weights``, ``shape``), so the follower runs on the perturbed rod unchanged.

    Parameters
    ----------
    robot : Robot
        The robot (after ``true_discretization``): geometry, Lambda per field,
        discretization.
    psi : ndarray, shape (n,)
        Magnetization angle of each segment, rad (the pattern's, plus any spread).
    weights : ndarray, shape (n,)
        Weights of the magnetic term: the discretization's, times the relative field
        magnitude at each node (``field_nonuniformity``).
    """

    robot: Robot
    psi: FloatArray
    weights: FloatArray

    def __post_init__(self) -> None:
        for name in ("psi", "weights"):
            arr = np.array(getattr(self, name), dtype=np.float64)
            if arr.shape != (self.robot.n,):
                raise RigInputError(
                    f"PlantRod.{name} must have shape ({self.robot.n},), got {arr.shape}"
                )
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def n(self) -> int:
        """Number of segments."""
        return self.robot.n

    @property
    def params(self) -> RobotParams:
        """Physical parameters of the robot."""
        return self.robot.params

    @property
    def discretization(self) -> str:
        """Discretization name."""
        return self.robot.discretization

    @cached_property
    def s_nodes(self) -> FloatArray:
        """(n,) normalized arc length of each angle."""
        return self.robot.s_nodes

    def shape(self, theta: FloatArray) -> FloatArray:
        """(..., n + 1, 2) centreline points (m) of the angles ``theta`` (..., n)."""
        return self.robot.shape(theta)

    def smooth_shape(self, theta: FloatArray, *, samples: int = 201) -> FloatArray:
        """(..., samples, 2) corner-free centreline (m) for drawing.

        Its tip tangent is ``theta[-1]``.
        """
        return self.robot.smooth_shape(theta, samples=samples)


class PlantBuilder:
    """What the robot effects edit while a :class:`RobotPlant` is built."""

    def __init__(self, robot: Robot, scene: Scene) -> None:
        self.scene = scene
        self.robot = robot
        self._psi: FloatArray | None = None
        self._weights: FloatArray | None = None
        self.tau_s: float = 0.0
        self.parts: list[str] = []

    @property
    def psi(self) -> FloatArray:
        """(n,) psi of the current robot (rad); the pattern's until an effect sets it."""
        return self.robot.psi if self._psi is None else self._psi

    @psi.setter
    def psi(self, value: FloatArray) -> None:
        self._psi = np.asarray(value, dtype=np.float64)

    @property
    def weights(self) -> FloatArray:
        """(n,) weights of the current robot; the discretization's until an effect sets them."""
        return self.robot.weights if self._weights is None else self._weights

    @weights.setter
    def weights(self, value: FloatArray) -> None:
        self._weights = np.asarray(value, dtype=np.float64)

    def set_robot(self, robot: Robot) -> None:
        """Replace the robot (its psi and weights follow it; only the first effect may)."""
        if self._psi is not None or self._weights is not None:
            raise SceneError(
                "robot effects: the discretization must change before psi or the weights"
            )
        self.robot = robot


# --------------------------------------------------------------------------- effects
@register_effect("robot", "true_discretization")
@dataclass(frozen=True)
class TrueDiscretization:
    """The simulated "true" robot is discretized finer than the predictor's model.

    Parameters
    ----------
    n_true : int
        Number of segments of the true robot, in [1, MAX_SEGMENTS] (20000).
    discretization : str
        Discretization of the true robot (``paper`` or ``trapezoid``; the second-order
        ``trapezoid`` is closer to the continuum).
    """

    n_true: int = 40
    discretization: str = "trapezoid"

    def __post_init__(self) -> None:
        ok = isinstance(self.n_true, (int, np.integer)) and not isinstance(self.n_true, bool)
        check_parameter(
            self,
            "n_true",
            ok and 1 <= int(self.n_true) <= MAX_SEGMENTS,
            f"whole number in [1, {MAX_SEGMENTS}]",
        )
        check_parameter(
            self,
            "discretization",
            self.discretization in DISCRETIZATIONS,
            "one of " + ", ".join(sorted(DISCRETIZATIONS)),
        )

    def install_on_plant(self, builder: PlantBuilder) -> None:
        """Swap the robot for the finer one (same parameters and pattern)."""
        get_discretization(self.discretization)
        builder.set_robot(
            builder.robot.with_(n=int(self.n_true), discretization=self.discretization)
        )
        builder.parts.append("true_discretization")


@register_effect("robot", "psi_spread")
@dataclass(frozen=True)
class PsiSpread:
    """Fabrication spread of the magnetization angle: Gaussian noise on psi per segment.

    Parameters
    ----------
    sigma_deg : float
        Standard deviation of each segment's psi error, deg, in [0, 45]; drawn once when
        the plant is built, independently per segment of the simulated robot, from the
        scene's stream ``"plant"`` (the same scene seed gives the same robot).
    """

    sigma_deg: float = 2.0

    def __post_init__(self) -> None:
        check_number(self, "sigma_deg", low=0.0, high=45.0, unit="deg")

    def install_on_plant(self, builder: PlantBuilder) -> None:
        """Add the spread to psi."""
        rng = builder.scene.rng(PSI_SPREAD_STREAM)
        noise = rng.normal(0.0, math.radians(self.sigma_deg), builder.robot.n)
        builder.psi = builder.psi + noise
        builder.parts.append("psi_spread")


@register_effect("robot", "field_nonuniformity")
@dataclass(frozen=True)
class FieldNonuniformity:
    """The field magnitude changes linearly along the robot (direction unchanged).

    ``|H|(l) = |H| (1 + gradient_per_mm * l)`` with ``l`` the arc length from the clamp
    exit in mm: ``|H|`` is the field at the clamp exit. Each segment's magnetic term is
    scaled by its node's factor, which is exact in the energy model (the torque of a
    segment is linear in the local |H|).

    Parameters
    ----------
    gradient_per_mm : float
        Relative change of |H| per mm along the robot, 1/mm, in [-0.02, 0.02]
        (0.002 = 0.2 %/mm, 5 % over 25 mm). The field must stay positive over the robot.
    """

    gradient_per_mm: float = 0.002

    def __post_init__(self) -> None:
        check_number(self, "gradient_per_mm", low=-0.02, high=0.02, unit="1/mm")

    def install_on_plant(self, builder: PlantBuilder) -> None:
        """Scale the weights of the magnetic term by the local field."""
        robot = builder.robot
        length_mm = robot.params.free_length_m * 1e3
        factor = 1.0 + self.gradient_per_mm * robot.s_nodes * length_mm
        if np.any(factor <= 0.0):
            raise SceneError(
                "effect robot.field_nonuniformity: "
                f"gradient_per_mm={self.gradient_per_mm:g} 1/mm makes the field "
                f"reverse along the {length_mm:g} mm robot; allowed: > {-1.0 / length_mm:g} 1/mm"
            )
        builder.weights = builder.weights * factor
        builder.parts.append("field_nonuniformity")


@register_effect("robot", "relaxation")
@dataclass(frozen=True)
class Relaxation:
    """Relaxation dynamics: the posture lags the equilibrium with a first-order response.

    Between two updates ``dt`` apart the posture moves toward the equilibrium of the new
    field: ``theta <- theta_eq + (theta - theta_eq) exp(-dt / tau_s)`` (every angle with
    the same time constant; the branch is still chosen quasi-statically, so a snap
    happens where the equilibrium's branch ends and the posture then swings over).

    Parameters
    ----------
    tau_s : float
        Time constant, s, in [0, 60] (0 = instant, as without the effect).
    """

    tau_s: float = 0.05

    def __post_init__(self) -> None:
        check_number(self, "tau_s", low=0.0, high=60.0, unit="s")

    def install_on_plant(self, builder: PlantBuilder) -> None:
        """Set the plant's time constant."""
        builder.tau_s = float(self.tau_s)
        builder.parts.append("relaxation")


# ----------------------------------------------------------------------------- plant
@dataclass(frozen=True, eq=False)
class PlantState:
    """The simulated robot after one :meth:`RobotPlant.update` (arrays read-only).

    Attributes
    ----------
    theta : ndarray, shape (n,)
        Segment angles of the posture, rad (model.md); lagging the equilibrium with
        ``relaxation``.
    shape_xy_m : ndarray, shape (n + 1, 2)
        Centreline points (x, y) from the clamp exit to the tip, m.
    tip_rad : float
        Tip angle ``theta[-1]``, rad (unwrapped).
    branch : int
        Equilibrium branch index (increments at every snap or bifurcation).
    stable : bool
        The equilibrium is stable (positive definite Hessian).
    margin : float
        Smallest Hessian eigenvalue of the equilibrium (dimensionless).
    snapped : bool
        The branch ended during this update and the robot snapped.
    phi : float
        Field direction used, rad (unwrapped near the previous one).
    magnitude : float
        In-plane field magnitude at the clamp exit, A/m.
    t : float
        Time of the update, s.
    """

    theta: FloatArray
    shape_xy_m: FloatArray
    tip_rad: float
    branch: int
    stable: bool
    margin: float
    snapped: bool
    phi: float
    magnitude: float
    t: float = 0.0


def _frozen(values: ArrayLike) -> FloatArray:
    arr = np.array(values, dtype=np.float64)
    arr.flags.writeable = False
    return arr


class RobotPlant:
    """The simulated robot: the robot file's robot, made non-ideal by the scene's robot effects.

    Parameters
    ----------
    robot : Robot
        The robot as described (e.g. :func:`amscr_ros.rig.robot_config.load_robot`); the
        predictor uses this one.
    scene : Scene, optional
        Its ``robot`` effects are built in :data:`PLANT_EFFECT_ORDER`; default the ideal
        scene.

    Attributes
    ----------
    model_robot : Robot
        The robot as given.
    rod : PlantRod
        The rod simulated (true discretization, psi, weights).
    tau_s : float
        Relaxation time constant, s (0: instant equilibrium).
    parts : tuple of str
        Names of the effects built (empty for the ideal plant).
    state : PlantState
        The latest state (straight, no field, before the first update).
    """

    def __init__(self, robot: Robot, *, scene: Scene | None = None) -> None:
        if not isinstance(robot, Robot):
            raise RigInputError(
                f"robot must be an amscr_ros.model.Robot, got {type(robot).__name__}"
            )
        self.scene = scene if scene is not None else Scene.ideal()
        if not isinstance(self.scene, Scene):
            raise RigInputError(f"scene must be a Scene, got {type(self.scene).__name__}")
        self.model_robot = robot
        builder = PlantBuilder(robot, self.scene)
        effects = self.scene.effects_in("robot")
        for name in PLANT_EFFECT_ORDER:
            effect = effects.get(name)
            if effect is not None:
                effect.install_on_plant(builder)  # type: ignore[attr-defined]
        self.parts: tuple[str, ...] = tuple(builder.parts)
        self.rod = PlantRod(builder.robot, builder.psi, builder.weights)
        self.tau_s = float(builder.tau_s)
        self.follower = BranchFollower(self.rod)  # type: ignore[arg-type]  # duck-typed Robot
        self._theta = np.zeros(self.rod.n)
        self._t: float | None = None
        self.state = self._make_state(snapped=False, t=0.0)

    @property
    def robot(self) -> Robot:
        """The simulated robot (after ``true_discretization``)."""
        return self.rod.robot

    def reset(self) -> None:
        """Back to straight with no field (the scene's psi spread is kept)."""
        self.follower.reset()
        self._theta = np.zeros(self.rod.n)
        self._t = None
        self.state = self._make_state(snapped=False, t=0.0)

    def update(self, field_a_per_m: ArrayLike, t: float) -> PlantState:
        """Move the robot to the field ``field_a_per_m`` at time ``t``.

        Parameters
        ----------
        field_a_per_m : array_like, shape (3,)
            The field at the robot, A/m (the z component is ignored; see the module
            docstring).
        t : float
            Time, s (finite).

        Returns
        -------
        PlantState

        Raises
        ------
        RigInputError
            A field that is not 3 finite numbers, or a non-finite time.
        """
        h = validate_array("field at the robot (A/m)", field_a_per_m, error=RigInputError)
        if h.shape != (3,):
            raise RigInputError(f"field at the robot (A/m) must have shape (3,), got {h.shape}")
        t = validate_time("plant update", t)
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t if self._t is None else max(self._t, t)
        mag, phi = field_magnitude_direction(h, reference_rad=self.follower.phi_rad)
        events = self.follower.update(float(phi), float(mag))
        target = self.follower.theta
        if self.tau_s > 0.0:
            self._theta = target + (self._theta - target) * math.exp(-dt / self.tau_s)
        else:
            self._theta = target.copy()
        self.state = self._make_state(snapped=any(ev.kind == "snap" for ev in events), t=self._t)
        return self.state

    def _make_state(self, *, snapped: bool, t: float) -> PlantState:
        f = self.follower
        theta = _frozen(self._theta)
        return PlantState(
            theta=theta,
            shape_xy_m=_frozen(self.rod.shape(self._theta)),
            tip_rad=float(theta[-1]),
            branch=int(f.branch),
            stable=bool(f.margin > 0.0),
            margin=float(f.margin),
            snapped=bool(snapped),
            phi=float(f.phi_rad),
            magnitude=float(f.magnitude_a_per_m),
            t=float(t),
        )

    def __repr__(self) -> str:
        return (
            f"RobotPlant(robot={self.model_robot.name!r}, scene={self.scene.name!r}, "
            f"parts={self.parts!r})"
        )
