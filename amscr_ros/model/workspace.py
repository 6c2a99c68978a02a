"""Workspace of a pattern: the extreme tip angles on the branch that starts at phi = 0.

The robot starts straight, the field is ramped up at phi = 0, then phi is swept up (+)
and down (-) on that stable branch until it ends (the first fold). Reported per side
(model.md, "Workspace"): the extreme tip angle reached before the snap, the tip angle at
the snap (smaller in magnitude when the tip peaks before the fold) and the phi of the
snap. The usable workspace is +-max(|theta_max-|, |theta_max+|).

Two engines give the same numbers: :func:`workspace` follows one robot with speculative
batching (:func:`~amscr_ros.model.continuation.follow`); :func:`workspace_batch` runs
many robots in lock-step (:func:`~amscr_ros.model.continuation.advance`) for design scans.
Extremes between samples start from the parabola through the three samples around the
largest one and are then solved exactly (Newton on d tip / d phi = 0, see
:func:`refine_peaks`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from amscr_ros.model.accel import compiled, default_threads, resolve_engine
from amscr_ros.model.budget import check_budget, estimate_seconds
from amscr_ros.model.continuation import ContinuationOptions, advance, follow, kernel_options
from amscr_ros.model.errors import validate_scalar
from amscr_ros.model.response import RAMP_WAYPOINTS
from amscr_ros.model.robot import Robot

Array = NDArray[np.float64]

DEFAULT_PHI_LIMIT_RAD = float(np.radians(720.0))
DEFAULT_STEP_RAD = float(np.radians(2.0))


@dataclass(frozen=True)
class Workspace:
    """Workspace of one robot (angles in rad; ``nan`` where a side never snaps).

    Attributes
    ----------
    lam : float
    tip_at_zero : float
        Tip angle at phi = 0 after the ramp (0 for a symmetric pattern).
    max_plus, max_minus : float
        Largest / smallest tip angle on the + / - sweep before its snap.
    phi_at_max_plus, phi_at_max_minus : float
        Field direction where those are reached.
    snap_plus_phi, snap_minus_phi : float
        Field direction of the fold that ends each side (nan: none within the limit).
    snap_plus_tip, snap_minus_tip : float
        Tip angle at that fold.
    """

    lam: float
    tip_at_zero: float
    max_plus: float
    max_minus: float
    phi_at_max_plus: float
    phi_at_max_minus: float
    snap_plus_phi: float
    snap_plus_tip: float
    snap_minus_phi: float
    snap_minus_tip: float

    @property
    def usable(self) -> float:
        """Half-width of the usable workspace, max(|theta_max-|, |theta_max+|) (rad)."""
        return max(abs(self.max_minus), abs(self.max_plus))

    def as_dict(self) -> dict[str, float | None]:
        """JSON-friendly, in degrees (None where a side never snaps)."""

        def deg(x: float) -> float | None:
            return None if not np.isfinite(x) else float(np.degrees(x))

        return {
            "lambda": self.lam,
            "tip_at_zero_deg": deg(self.tip_at_zero),
            "max_plus_deg": deg(self.max_plus),
            "max_minus_deg": deg(self.max_minus),
            "phi_at_max_plus_deg": deg(self.phi_at_max_plus),
            "phi_at_max_minus_deg": deg(self.phi_at_max_minus),
            "snap_plus_phi_deg": deg(self.snap_plus_phi),
            "snap_plus_tip_deg": deg(self.snap_plus_tip),
            "snap_minus_phi_deg": deg(self.snap_minus_phi),
            "snap_minus_tip_deg": deg(self.snap_minus_tip),
            "usable_deg": deg(self.usable),
        }


def refine_peaks(
    theta: Array,
    phi: Array,
    lo: Array,
    hi: Array,
    psi: Array,
    weights: Array,
    lam: Array,
    *,
    max_iter: int = 10,
    tol: float = 1e-12,
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Exact extremes of the tip angle along branches: Newton on d tip / d phi = 0.

    With t = d theta / d phi = H^-1 (mu cos c) and, differentiating g = 0 twice,
    t' = -H^-1 (mu sin c (1 - t)^2), each member iterates phi <- phi - t_n / t'_n from its
    parabola vertex, staying inside its sample bracket [lo, hi] (batched: (B,) phi,
    (B, n) theta and psi). Returns phi*, the tip angle there, and which members converged.
    """
    from amscr_ros.model import energy as E
    from amscr_ros.model.linalg import factor_and_solve
    from amscr_ros.model.solver import newton_correct

    theta = np.array(theta, dtype=np.float64, copy=True)
    phi = np.array(phi, dtype=np.float64, copy=True)
    bsz, n = theta.shape
    wn = np.asarray(weights, dtype=np.float64) / n**2
    mu = np.asarray(lam, dtype=np.float64)[:, None] * wn
    kd = E.stiffness_diagonal(n)
    ok = np.zeros(bsz, dtype=bool)
    for _ in range(max_iter):
        alpha = phi[:, None] - psi
        corr = newton_correct(theta, alpha, mu)
        theta = corr.theta
        c = alpha - theta
        co, si = np.cos(c), np.sin(c)
        hd = kd + mu * co
        both, _ = factor_and_solve(np.vstack([hd, hd]), np.vstack([mu * co, -mu * si]))
        t = both[:bsz]
        # t' = H^-1 (-mu sin c (1 - t)^2): solve with the same matrix
        tp, _ = factor_and_solve(hd, -mu * si * (1.0 - t) ** 2)
        step = -t[:, -1] / np.where(tp[:, -1] == 0.0, np.inf, tp[:, -1])
        new = np.clip(phi + step, lo, hi)
        theta = theta + (new - phi)[:, None] * t
        moved = np.abs(new - phi)
        phi = new
        ok = corr.converged & (moved <= tol)
        if np.all(ok):
            break
    alpha = phi[:, None] - psi
    final = newton_correct(theta, alpha, mu)
    inside = (phi > np.minimum(lo, hi)) & (phi < np.maximum(lo, hi))
    return phi, final.theta[:, -1], ok & final.converged & inside


def refine_extreme(x: Array, y: Array, *, maximum: bool) -> tuple[float, float]:
    """Extreme of sampled y(x): the sample, improved by a parabola through its neighbours.

    Returns (x_extreme, y_extreme). A sample at either end is returned as it is.
    """
    yy = y if maximum else -y
    k = int(np.argmax(yy))
    if 0 < k < yy.size - 1:
        x0, x1, x2 = x[k - 1], x[k], x[k + 1]
        y0, y1, y2 = yy[k - 1], yy[k], yy[k + 1]
        d01, d12, d02 = x1 - x0, x2 - x1, x2 - x0
        if d01 > 0 and d12 > 0 or d01 < 0 and d12 < 0:
            # divided differences: parabola p(x) = y1 + b (x - x1) + c (x - x1)^2
            c = ((y2 - y1) / d12 - (y1 - y0) / d01) / d02
            b = (y2 - y1) / d12 - c * d12
            if c < 0:
                dx = -b / (2 * c)
                if abs(dx) <= max(abs(d01), abs(d12)):
                    ym = y1 + b * dx + c * dx * dx
                    return float(x1 + dx), float(ym if maximum else -ym)
    return float(x[k]), float(y[k])


def workspace(
    robot: Robot,
    *,
    phi_limit_rad: float = DEFAULT_PHI_LIMIT_RAD,
    step_rad: float = DEFAULT_STEP_RAD,
    options: ContinuationOptions = ContinuationOptions(),
    engine: str | None = None,
) -> Workspace:
    """Workspace of one robot (see module docstring).

    Parameters
    ----------
    phi_limit_rad : float
        How far each side is swept when it does not snap (rad).
    step_rad : float
        Sampling step of phi (rad); extremes and folds are solved exactly between samples.
    engine : str, optional
        ``"c"``, ``"numpy"`` or None (the default, :mod:`amscr_ros.model.accel`); the
        compiled one runs the whole workspace (ramp, sweeps, folds, extremes) in C.
    """
    limit = validate_scalar("phi limit (rad)", phi_limit_rad, low=1e-3, high=1e4)
    step = validate_scalar("phi step (rad)", step_rad, low=1e-6, high=1.0)
    count = int(np.floor(limit / step + 0.5)) + 1
    name = resolve_engine(engine)
    check_workspace_budget(robot.n, count, 1, 2, name, what=f"a workspace at n = {robot.n}")
    grid = np.arange(0.0, limit + 0.5 * step, step)
    kernel = _workspaces_c if name == "c" else _workspaces_numpy
    tip0, ext, phi_ext, snap_phi, snap_tip = (
        a[..., 0]
        for a in kernel(
            robot.psi[None, :], robot.weights, np.array([robot.lam]), grid, (1, -1), options
        )  # fmt: skip
    )
    return Workspace(
        robot.lam, float(tip0), float(ext[0]), float(ext[1]), float(phi_ext[0]),
        float(phi_ext[1]), float(snap_phi[0]), float(snap_tip[0]), float(snap_phi[1]),
        float(snap_tip[1]),
    )  # fmt: skip


def workspace_cost(
    n: int, samples: int, members: int, sides: int, engine: str
) -> tuple[float, float]:
    """(bytes held per robot, estimated seconds for all) of ``members`` workspaces.

    Each side of each robot is at most ``samples`` waypoints after a 21-waypoint ramp, at
    about three Newton iterations a waypoint; the numpy path keeps every state of a
    sweep, the compiled one a few rods.
    """
    steps = 3.0 * members * (RAMP_WAYPOINTS + sides * samples)
    per_robot = 8.0 * n * (3 * samples + 40 if engine == "numpy" else 40)
    return per_robot, estimate_seconds("step", engine, steps, n)


def check_workspace_budget(
    n: int, samples: int, members: int, sides: int, engine: str, *, what: str
) -> None:
    """Refuse workspaces above the budget (:mod:`.budget`); the memory is per robot."""
    per_robot, seconds = workspace_cost(n, samples, members, sides, engine)
    check_budget(
        what,
        memory_bytes=per_robot,
        seconds=seconds,
        advice="fewer segments, a larger phi step or a smaller phi limit"
        + (", or fewer robots (psi_tip values)" if members > 1 else ""),
    )


WorkspaceArrays = tuple[Array, Array, Array, Array, Array]
"""tip0 (B,), and per side (S, B): extreme tip angle, its phi, snap phi, snap tip (rad)."""


def _workspaces_numpy(
    psi: Array,
    weights: Array,
    lam: Array,
    grid: Array,
    sides: tuple[int, ...],
    options: ContinuationOptions,
) -> WorkspaceArrays:
    """Workspaces of robots psi (B, n), lam (B,), one by one (numpy path of :func:`workspace`).

    Each side ``sign`` of ``sides`` is swept through ``sign * grid``.
    """
    bsz, n = psi.shape
    nside = len(sides)
    tip0 = np.empty(bsz)
    ext, phi_ext, snap_phi, snap_tip = (np.full((nside, bsz), np.nan) for _ in range(4))
    for b in range(bsz):
        ramp = follow(
            np.zeros(n), psi[b], weights, np.zeros(RAMP_WAYPOINTS),
            np.linspace(0.0, lam[b], RAMP_WAYPOINTS), options=options, engine="numpy",
        )  # fmt: skip
        start = ramp.theta[-1]
        tip0[b] = start[-1]
        peaks: list[tuple[int, Array, float, float, float]] = []  # side, theta, x, lo, hi
        for side, sign in enumerate(sides):
            phis = sign * grid
            res = follow(
                start, psi[b], weights, phis, np.full(phis.size, lam[b]),
                stop_at_fold=True, options=options, engine="numpy",
            )  # fmt: skip
            tips = res.theta[: res.reached, -1]
            ph = phis[: res.reached]
            folds = [ev for ev in res.events if ev.kind == "fold"]
            if folds:
                ph = np.append(ph, folds[0].phi)
                tips = np.append(tips, folds[0].tip_before)
                snap_phi[side, b], snap_tip[side, b] = folds[0].phi, folds[0].tip_before
            phi_ext[side, b], ext[side, b] = refine_extreme(ph, tips, maximum=sign > 0)
            k = int(np.argmax(tips if sign > 0 else -tips))
            if 0 < k < res.reached - 1:
                lo, hi = min(ph[k - 1], ph[k + 1]), max(ph[k - 1], ph[k + 1])
                peaks.append((side, res.theta[k], phi_ext[side, b], lo, hi))
        if peaks:
            # the sides' interior extremes solved exactly in one batch
            px, py, good = refine_peaks(
                np.array([p[1] for p in peaks]),
                np.array([p[2] for p in peaks]),
                np.array([p[3] for p in peaks]),
                np.array([p[4] for p in peaks]),
                np.tile(psi[b], (len(peaks), 1)),
                weights,
                np.full(len(peaks), lam[b]),
            )
            for (side, *_), x, y, ok in zip(peaks, px, py, good, strict=True):
                if ok:
                    phi_ext[side, b], ext[side, b] = float(x), float(y)
    return tip0, ext, phi_ext, snap_phi, snap_tip


def _workspaces_c(
    psi: Array,
    weights: Array,
    lam: Array,
    grid: Array,
    sides: tuple[int, ...],
    options: ContinuationOptions,
) -> WorkspaceArrays:
    """:func:`_workspaces_numpy` by the compiled kernel, the robots on every core.

    The same steps in C (the ramp, each side waypoint by waypoint to its first fold,
    located exactly, the extreme refined by Newton on d tip / d phi = 0). A robot it hands
    back (a segment beyond its step limit) is computed by the numpy path.
    """
    ck = compiled()
    assert ck is not None  # resolve_engine checked it
    bsz, n = psi.shape
    nside = len(sides)
    tip0 = np.empty(bsz)
    ext, phi_ext, snap_phi, snap_tip = (np.full((nside, bsz), np.nan) for _ in range(4))
    status = np.zeros(bsz, dtype=np.uint8)
    ck.workspaces(
        np.ascontiguousarray(psi), np.ascontiguousarray(weights / float(n * n)),
        np.ascontiguousarray(lam, dtype=np.float64), np.ascontiguousarray(grid),
        np.asarray(sides, dtype=np.int64), np.linspace(0.0, 1.0, RAMP_WAYPOINTS),
        tip0, ext, phi_ext, snap_phi, snap_tip, status, kernel_options(options),
        default_threads(),
    )  # fmt: skip
    back = np.flatnonzero(status)
    if back.size:  # only a step limit hands a robot back
        sub = _workspaces_numpy(psi[back], weights, lam[back], grid, sides, options)
        tip0[back] = sub[0]
        for arr, part in zip((ext, phi_ext, snap_phi, snap_tip), sub[1:], strict=True):
            arr[:, back] = part
    return tip0, ext, phi_ext, snap_phi, snap_tip


@dataclass(frozen=True)
class WorkspaceBatch:
    """Workspaces of B robots of equal n (arrays of shape (B,), rad; nan: no snap)."""

    lam: Array
    tip_at_zero: Array
    max_plus: Array
    max_minus: Array
    snap_plus_phi: Array
    snap_plus_tip: Array
    snap_minus_phi: Array
    snap_minus_tip: Array

    def member(self, b: int) -> Workspace:
        """Member ``b`` as a :class:`Workspace` (phi of the extremes not kept: nan)."""
        return Workspace(
            float(self.lam[b]),
            float(self.tip_at_zero[b]),
            float(self.max_plus[b]),
            float(self.max_minus[b]),
            float("nan"),
            float("nan"),
            float(self.snap_plus_phi[b]),
            float(self.snap_plus_tip[b]),
            float(self.snap_minus_phi[b]),
            float(self.snap_minus_tip[b]),
        )


def workspace_batch(
    psi: Array,
    weights: Array,
    lam: Array | float,
    *,
    phi_limit_rad: float = DEFAULT_PHI_LIMIT_RAD,
    options: ContinuationOptions = ContinuationOptions(),
    sides: tuple[int, ...] = (1, -1),
    engine: str | None = None,
) -> WorkspaceBatch:
    """Workspaces of a batch of robots (psi (B, n), lam (B,) or scalar).

    The numpy engine runs them in lock-step (:func:`advance`, every accepted state a
    sample); the compiled one runs each as :func:`workspace` does (``DEFAULT_STEP_RAD``
    samples), on every core. Extremes and folds are solved exactly either way, so both
    agree to the solver tolerance.
    """
    psi = np.atleast_2d(np.asarray(psi, dtype=np.float64))
    bsz, n = psi.shape
    lam_b = np.broadcast_to(np.asarray(lam, dtype=np.float64), (bsz,)).copy()
    name = resolve_engine(engine)
    samples = int(np.floor(phi_limit_rad / DEFAULT_STEP_RAD + 0.5)) + 1
    if name == "numpy":  # the lock-step path samples every accepted step (max_step)
        samples = int(np.floor(phi_limit_rad / options.max_step)) + 50
    per_robot, seconds = workspace_cost(n, samples, bsz, len(sides), name)
    check_budget(
        f"{bsz} workspaces at n = {n}",
        memory_bytes=per_robot * bsz,
        seconds=seconds,
        advice="fewer robots (psi_tip values), fewer segments or a smaller phi limit",
    )
    if name == "c":
        grid = np.arange(0.0, phi_limit_rad + 0.5 * DEFAULT_STEP_RAD, DEFAULT_STEP_RAD)
        tip0, ext, _, snap_phi, snap_tip = _workspaces_c(psi, weights, lam_b, grid, sides, options)
        nan = np.full(bsz, np.nan)

        def side(arr: Array, s: int) -> Array:
            return arr[sides.index(s)] if s in sides else nan

        return WorkspaceBatch(
            lam_b, tip0, side(ext, 1), side(ext, -1), side(snap_phi, 1), side(snap_tip, 1),
            side(snap_phi, -1), side(snap_tip, -1),
        )  # fmt: skip
    ramp = advance(
        np.zeros((bsz, n)), psi, weights, phi0=0.0, lam0=0.0, phi1=0.0, lam1=lam_b, options=options
    )
    start = ramp.theta
    nside = len(sides)
    theta0 = np.tile(start, (nside, 1))
    psi2 = np.tile(psi, (nside, 1))
    lam2 = np.tile(lam_b, nside)
    phi_end = np.concatenate([np.full(bsz, s * phi_limit_rad) for s in sides])
    res = advance(
        theta0,
        psi2,
        weights,
        phi0=0.0,
        lam0=lam2,
        phi1=phi_end,
        lam1=lam2,
        stop_at_fold=True,
        record=True,
        options=options,
    )
    smp = res.samples
    ext = np.full(nside * bsz, np.nan)
    snap_phi = np.full(nside * bsz, np.nan)
    snap_tip = np.full(nside * bsz, np.nan)
    for ev in res.events:
        if ev.kind == "fold":
            snap_phi[ev.member] = ev.phi
            snap_tip[ev.member] = ev.tip_before
    order = np.lexsort((smp["t"], smp["member"]))
    mem, ph, tip, ths = (
        smp["member"][order],
        smp["phi"][order],
        smp["tip"][order],
        smp["theta"][order],
    )
    bounds = np.searchsorted(mem, np.arange(nside * bsz + 1))
    # interior extremes: parabola vertex first, then Newton on d tip / d phi = 0 (batched)
    peak: dict[str, list[Any]] = {"m": [], "theta": [], "x": [], "lo": [], "hi": []}
    for m in range(nside * bsz):
        x = ph[bounds[m] : bounds[m + 1]]
        y = tip[bounds[m] : bounds[m + 1]]
        maximum = sides[m // bsz] > 0
        k = int(np.argmax(y if maximum else -y))
        if np.isfinite(snap_phi[m]):
            x, y = np.append(x, snap_phi[m]), np.append(y, snap_tip[m])
        xv, ext[m] = refine_extreme(x, y, maximum=maximum)
        if 0 < k < bounds[m + 1] - bounds[m] - 1 and (
            y[k] >= y.max() if maximum else y[k] <= y.min()
        ):
            peak["m"].append(m)
            peak["theta"].append(ths[bounds[m] + k])
            peak["x"].append(xv)
            peak["lo"].append(min(x[k - 1], x[k + 1]))
            peak["hi"].append(max(x[k - 1], x[k + 1]))
    if peak["m"]:
        idx = np.asarray(peak["m"])
        _, ptip, good = refine_peaks(
            np.asarray(peak["theta"]),
            np.asarray(peak["x"]),
            np.asarray(peak["lo"]),
            np.asarray(peak["hi"]),
            psi2[idx],
            weights,
            lam2[idx],
        )
        ext[idx[good]] = ptip[good]
    by_side = {s: slice(i * bsz, (i + 1) * bsz) for i, s in enumerate(sides)}
    nan = np.full(bsz, np.nan)

    def pick(arr: Array, s: int) -> Array:
        return arr[by_side[s]] if s in by_side else nan

    return WorkspaceBatch(
        lam_b,
        start[:, -1].copy(),
        pick(ext, 1),
        pick(ext, -1),
        pick(snap_phi, 1),
        pick(snap_tip, 1),
        pick(snap_phi, -1),
        pick(snap_tip, -1),
    )
