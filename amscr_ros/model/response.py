"""What a real robot does under a field history: equilibria, sweeps, and a stateful follower.

* :func:`equilibrium`: one stable equilibrium from a given start (default: straight).
* :func:`respond`: start straight with no field, ramp the field magnitude up at the first
  direction, then follow every change by continuation, snapping where the branch ends
  (model.md, "Response to a field history").
* :class:`BranchFollower`: the same, one field update at a time (the simulated rig and
  the predictor node use it).

Angles are in rad and field magnitudes in A/m; degrees only at the edges.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.model import energy as E
from amscr_ros.model.accel import resolve_engine
from amscr_ros.model.budget import check_budget, estimate_seconds
from amscr_ros.model.continuation import BranchEvent, ContinuationOptions, PathResult, follow
from amscr_ros.model.errors import ModelInputError, validate_finite, validate_scalar
from amscr_ros.model.linalg import smallest_eigenpair, smallest_eigenvalue
from amscr_ros.model.robot import Robot
from amscr_ros.model.solver import MESSAGES, minimize

Array = NDArray[np.float64]

MAX_ABS_PHI_RAD = 1e6
"""Field directions are unwrapped angles; beyond this the cosine loses its precision."""


@dataclass(frozen=True)
class Snap:
    """A jump of the robot to another branch (angles in rad).

    ``phi_rad`` is where the branch ended (located to the continuation's ``min_step``),
    ``tip_before_rad`` the tip angle at the fold, ``tip_after_rad`` on the new branch.
    ``kind`` is ``"snap"``, or ``"bifurcation"`` where the robot moved on continuously
    (a pitchfork, as at phi = 180 deg from the straight state).
    """

    phi_rad: float
    lam: float
    tip_before_rad: float
    tip_after_rad: float
    kind: str
    segment: int

    def as_dict(self) -> dict[str, float | str | int]:
        """JSON-friendly, in degrees."""
        return {
            "phi_deg": float(np.degrees(self.phi_rad)),
            "tip_before_deg": float(np.degrees(self.tip_before_rad)),
            "tip_after_deg": float(np.degrees(self.tip_after_rad)),
            "lambda": self.lam,
            "kind": self.kind,
        }


def _snap_from_event(ev: BranchEvent) -> Snap:
    return Snap(ev.phi, ev.lam, ev.tip_before, ev.tip_after, ev.kind, ev.member)


@dataclass(frozen=True)
class Equilibrium:
    """One equilibrium posture.

    Attributes
    ----------
    theta : (n,) array
        Angles (rad).
    tip_rad : float
    stable : bool
        Hessian positive definite.
    margin : float
        Smallest Hessian eigenvalue (dimensionless; > 0 when stable).
    energy : float
        Dimensionless total energy.
    converged : bool
    message : str
    """

    theta: Array
    tip_rad: float
    stable: bool
    margin: float
    energy: float
    converged: bool
    message: str


def _field_lambda(robot: Robot, magnitude_a_per_m: ArrayLike | None) -> Array:
    if magnitude_a_per_m is None:
        return np.asarray(robot.lam, dtype=np.float64)
    mag = validate_finite("field magnitude (A/m)", magnitude_a_per_m)
    if np.any(mag < 0):
        raise ModelInputError(
            f"field magnitude (A/m) must be >= 0, got {float(mag[mag < 0].ravel()[0]):g}"
        )
    if np.any(mag > 1e8):
        raise ModelInputError(f"field magnitude (A/m) must be <= 1e8, got {float(mag.max()):g}")
    return robot.params.lam_per_field * mag


def validate_phi(name: str, phi: ArrayLike) -> Array:
    """Unwrapped field directions (rad): finite and within +-1e6 rad."""
    arr = validate_finite(name, phi)
    if np.any(np.abs(arr) > MAX_ABS_PHI_RAD):
        raise ModelInputError(
            f"{name} must be within +-{MAX_ABS_PHI_RAD:g} rad, got {float(np.max(np.abs(arr))):g}"
        )
    return arr


def equilibrium(
    robot: Robot,
    phi_rad: float,
    *,
    magnitude_a_per_m: float | None = None,
    theta0: ArrayLike | None = None,
) -> Equilibrium:
    """A stable equilibrium reached by relaxing from ``theta0`` (default: straight).

    At a symmetric start that is a saddle (the straight robot with the field behind it),
    the relaxation leaves toward a positive tip angle, deterministically.
    """
    phi = float(validate_phi("phi (rad)", phi_rad))
    lam = float(_field_lambda(robot, magnitude_a_per_m))
    th0 = (
        np.zeros(robot.n)
        if theta0 is None
        else validate_finite("theta0 (rad)", theta0).reshape(-1)
    )
    if th0.size != robot.n:
        raise ModelInputError(f"theta0 must have n = {robot.n} angles, got {th0.size}")
    alpha = phi - robot.psi
    mu = lam * robot.weights / robot.n**2
    res = minimize(th0[None, :], alpha, mu)
    th = res.theta[0]
    hd = E.hessian_diagonal(th[None, :], alpha, mu)
    margin = float(smallest_eigenvalue(hd)[0])
    return Equilibrium(
        th,
        float(th[-1]),
        bool(res.stable[0]),
        margin,
        float(E.total_energy(th[None, :], alpha, mu)[0]),
        bool(res.converged[0]),
        MESSAGES[int(res.status[0])],
    )


RAMP_WAYPOINTS = 21
"""The magnitude ramp from no field is followed through this many waypoints (5 % steps),
which the speculative batching of :func:`~amscr_ros.model.continuation.follow` corrects in
one or two batched solves."""


def ramp_up(
    robot: Robot,
    phi_rad: float,
    lam: float,
    *,
    options: ContinuationOptions = ContinuationOptions(),
    engine: str | None = None,
) -> PathResult:
    """Straight robot, no field -> Lambda = ``lam`` at direction ``phi_rad``.

    This is the coils being switched on. The last row of the result's ``theta`` is the
    ramped state.
    """
    lams = np.linspace(0.0, lam, RAMP_WAYPOINTS)
    return follow(
        np.zeros(robot.n),
        robot.psi,
        robot.weights,
        np.full(lams.size, phi_rad),
        lams,
        options=options,
        engine=engine,
    )


SNAP_STEPS = 2000.0
"""Solver steps a snap may cost (the relaxation of a long rod), for the time estimate."""


def _turns(phis: Array) -> float:
    """Half-turns swept by a path (snaps come at most a few per half-turn), at least 1."""
    return 1.0 + float(np.sum(np.abs(np.diff(phis)))) / np.pi


MAX_WAYPOINTS = 10_000_000
"""Waypoints of one sweep at most (80 MB of directions; the postures are budgeted apart)."""


def sweep_path(phi_deg: ArrayLike, step_deg: float = 0.5) -> Array:
    """Field directions (rad) visiting ``phi_deg`` in order in steps of at most ``step_deg``.

    Each leg between consecutive directions is split into equal steps no longer than
    ``step_deg``; the directions themselves are always visited.
    """
    pts = validate_finite("phi (deg)", phi_deg).ravel()
    if pts.size == 0:
        raise ModelInputError("phi (deg) needs at least one direction")
    step = validate_scalar("step (deg)", step_deg, low=1e-6, high=360.0)
    validate_phi("phi (deg)", np.radians(pts))
    counts = np.maximum(1.0, np.ceil(np.abs(np.diff(pts)) / step - 1e-9))
    total = 1 + float(np.sum(counts))
    if total > MAX_WAYPOINTS:
        raise ModelInputError(
            f"the sweep would have {total:.3g} waypoints in steps of {step:g} deg; at most "
            f"{MAX_WAYPOINTS:g}: use a larger step"
        )
    out = [pts[:1]]
    for a, b, k in zip(pts[:-1], pts[1:], counts.astype(np.int64), strict=True):
        out.append(np.linspace(a, b, k + 1)[1:])
    return np.radians(np.concatenate(out))


@dataclass(frozen=True)
class Response:
    """The robot's response to a field history.

    Attributes
    ----------
    phi_rad, magnitude_a_per_m, lam : (K,) arrays
        The field at each waypoint.
    theta : (K, n) array
        Posture at each waypoint (rad).
    stable : (K,) bool
    branch : (K,) int
        Branch index (increments at each snap or bifurcation).
    snaps : tuple of Snap
        Jumps, in order (``kind == "snap"``).
    events : tuple of Snap
        Every branch change, including continuous bifurcations.
    """

    robot: Robot
    phi_rad: Array
    magnitude_a_per_m: Array
    lam: Array
    theta: Array
    stable: NDArray[np.bool_]
    branch: NDArray[np.int64]
    events: tuple[Snap, ...]
    solves: int = field(default=0)

    @property
    def tip_rad(self) -> Array:
        """(K,) tip angle (rad)."""
        return self.theta[:, -1]

    @property
    def snaps(self) -> tuple[Snap, ...]:
        """The jumps (``kind == "snap"``)."""
        return tuple(ev for ev in self.events if ev.kind == "snap")

    def margins(self) -> Array:
        """(K,) smallest Hessian eigenvalue at each waypoint (computed on demand)."""
        alpha = self.phi_rad[:, None] - self.robot.psi
        mu = self.lam[:, None] * self.robot.weights / self.robot.n**2
        return smallest_eigenvalue(E.hessian_diagonal(self.theta, alpha, mu))

    def shapes(self) -> Array:
        """(K, n + 1, 2) centreline points (m)."""
        return self.robot.shape(self.theta)


def respond(
    robot: Robot,
    phi_rad: ArrayLike,
    magnitude_a_per_m: ArrayLike | None = None,
    *,
    options: ContinuationOptions = ContinuationOptions(),
    engine: str | None = None,
) -> Response:
    """Quasi-static response to a field history, starting straight with no field.

    Parameters
    ----------
    robot : Robot
    phi_rad : (K,) array
        Field direction at each waypoint (rad, unwrapped).
    magnitude_a_per_m : float or (K,) array, optional
        Field magnitude (A/m); default: the robot's working field.
    engine : str, optional
        ``"c"``, ``"numpy"`` or None (the default, :mod:`amscr_ros.model.accel`).
    """
    phis = np.atleast_1d(validate_phi("phi (rad)", phi_rad)).astype(np.float64).ravel()
    lams = np.broadcast_to(_field_lambda(robot, magnitude_a_per_m), phis.shape).astype(np.float64)
    if phis.size == 0:
        raise ModelInputError("phi (rad) needs at least one direction")
    check_budget(
        f"a response of {phis.size} waypoints at n = {robot.n}",
        memory_bytes=8.0 * robot.n * phis.size * 3,  # the postures, twice, and the tangents
        seconds=estimate_seconds(
            "step",
            resolve_engine(engine),
            3.0 * (phis.size + RAMP_WAYPOINTS) + SNAP_STEPS * _turns(phis),
            robot.n,
        ),
        advice="fewer waypoints (a larger step) or fewer segments",
    )
    ramp = ramp_up(robot, float(phis[0]), float(lams[0]), options=options, engine=engine)
    path = follow(
        ramp.theta[-1], robot.psi, robot.weights, phis, lams, options=options, engine=engine
    )
    events = tuple(_snap_from_event(ev) for ev in ramp.events) + tuple(
        _snap_from_event(ev) for ev in path.events
    )
    branch = path.branch + len(ramp.events)
    mags = (
        lams / robot.params.lam_per_field
        if robot.params.lam_per_field > 0
        else np.zeros_like(lams)
    )
    return Response(
        robot, phis, mags, lams, path.theta, path.stable, branch, events, ramp.solves + path.solves
    )


FOLLOW_PIECE = 4096
"""Waypoints followed at once by :meth:`BranchFollower.update` (a long move goes in pieces)."""


class BranchFollower:
    """Stateful quasi-static robot: feed it fields one at a time, it follows its branch.

    The robot starts straight with no field. Each :meth:`update` moves the field along
    a straight line in (direction, Lambda) from the previous field to the new one and
    follows the branch, snapping where it ends.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        options: ContinuationOptions = ContinuationOptions(),
        engine: str | None = None,
    ) -> None:
        self.robot = robot
        self.options = options
        self.engine = resolve_engine(engine)
        self.theta = np.zeros(robot.n)
        self.phi_rad = 0.0
        self.lam = 0.0
        self.branch = 0
        self._margin: float | None = None

    @property
    def magnitude_a_per_m(self) -> float:
        """Current field magnitude (A/m)."""
        k = self.robot.params.lam_per_field
        return self.lam / k if k > 0 else 0.0

    def reset(self) -> None:
        """Back to straight with no field."""
        self.theta = np.zeros(self.robot.n)
        self.phi_rad, self.lam, self.branch, self._margin = 0.0, 0.0, 0, None

    def update(
        self, phi_rad: float, magnitude_a_per_m: float, *, max_step_rad: float | None = None
    ) -> tuple[Snap, ...]:
        """Move to a new field; returns the branch changes met on the way."""
        phi = float(validate_phi("phi (rad)", phi_rad))
        lam = float(_field_lambda(self.robot, magnitude_a_per_m))
        if self.lam == 0.0 and np.allclose(self.theta, 0.0):
            # no field yet: the direction of a field of zero magnitude is irrelevant
            self.phi_rad = phi
        if phi == self.phi_rad and lam == self.lam:
            return ()
        step = self.options.max_step if max_step_rad is None else max_step_rad
        k = max(1, int(np.ceil(abs(phi - self.phi_rad) / step)))
        events: list[BranchEvent] = []
        theta = self.theta
        # a long move in pieces of FOLLOW_PIECE waypoints: memory bounded by the piece
        dphi, dlam = (phi - self.phi_rad) / k, (lam - self.lam) / k
        for j0 in range(0, k, FOLLOW_PIECE):
            j1 = min(j0 + FOLLOW_PIECE, k)
            # np.linspace(self.phi_rad, phi, k + 1)[j0 : j1 + 1], without the whole of it
            idx = np.arange(j0, j1 + 1, dtype=np.float64)
            phis: Array = idx * dphi + self.phi_rad
            lams: Array = idx * dlam + self.lam
            if j1 == k:
                phis[-1], lams[-1] = phi, lam
            res = follow(
                theta,
                self.robot.psi,
                self.robot.weights,
                phis,
                lams,
                options=self.options,
                engine=self.engine,
            )
            theta = res.theta[-1].copy()
            events.extend(res.events)
        self.theta = theta
        self.phi_rad, self.lam = phi, lam
        self.branch += len(events)
        self._margin = None
        return tuple(_snap_from_event(ev) for ev in events)

    @property
    def tip_rad(self) -> float:
        """Current tip angle (rad)."""
        return float(self.theta[-1])

    @property
    def margin(self) -> float:
        """Smallest Hessian eigenvalue of the current posture."""
        if self._margin is None:
            alpha = self.phi_rad - self.robot.psi
            mu = self.lam * self.robot.weights / self.robot.n**2
            self._margin = float(
                smallest_eigenvalue(E.hessian_diagonal(self.theta[None, :], alpha, mu))[0]
            )
        return self._margin

    def shape(self) -> Array:
        """(n + 1, 2) centreline points (m)."""
        return self.robot.shape(self.theta)


__all__ = [
    "Equilibrium",
    "Response",
    "Snap",
    "BranchFollower",
    "equilibrium",
    "respond",
    "sweep_path",
    "validate_phi",
    "smallest_eigenpair",
]
