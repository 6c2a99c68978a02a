"""Reduced energy maps E*(phi, theta_n): the reference analysis' main picture.

For every field direction phi and assumed tip angle theta_n, the energy is minimized
over theta_1 .. theta_{n-1}. Local minima of E*(phi, .) are the stable postures at phi;
a minimum that disappears as phi moves is a snap.

Which inner minimum: the inner problem (tip held) has Hessian
K_DD + diag(mu cos(.)), K_DD the Dirichlet-Dirichlet stiffness whose smallest eigenvalue
is 4 sin^2(pi / 2n). It is therefore strictly convex, and its minimum unique, whenever
Lambda < 4 n^2 sin^2(pi / 2n) (about pi^2 = 9.87; the calibrated default robot has
Lambda = 4.29). Above that the map reports the inner minimum reached by continuation in
theta_n from theta_n = 0 (the straight robot, as the reference's straight initial guess),
rows warm-started by the exact tangent d theta / d theta_n; points whose inner Hessian is
not positive definite are flagged in ``inner_stable``.

Speed: one batched Newton solve per tip-angle row over all phi at once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.model import energy as E
from amscr_ros.model.accel import compiled, default_threads, resolve_engine
from amscr_ros.model.budget import check_budget, estimate_seconds
from amscr_ros.model.errors import ModelInputError, validate_finite
from amscr_ros.model.linalg import factor_and_solve
from amscr_ros.model.robot import Robot
from amscr_ros.model.solver import effective_xtol, minimize, newton_columns

Array = NDArray[np.float64]


def convexity_limit(n: int) -> float:
    """Lambda below which the inner problem of the map is strictly convex: 4 n^2 sin^2(pi/2n)."""
    return float(4.0 * n * n * np.sin(np.pi / (2.0 * n)) ** 2) if n > 1 else float("inf")


@dataclass(frozen=True)
class EnergyMap:
    """E*(phi, theta_n) on a grid (dimensionless; multiply by ``energy_scale_j`` for J).

    Attributes
    ----------
    phi_rad : (P,) array
    tip_rad : (T,) array
    total, elastic, magnetic : (T, P) arrays
        Reduced energy and its parts at the inner minimizer.
    inner_stable : (T, P) bool
        Inner Hessian positive definite (the reported point is an inner minimum).
    energy_scale_j : float
        E I n / L (J per dimensionless unit).
    robot : Robot
    """

    phi_rad: Array
    tip_rad: Array
    total: Array
    elastic: Array
    magnetic: Array
    inner_stable: NDArray[np.bool_]
    energy_scale_j: float
    robot: Robot

    def minima(self) -> tuple[Array, Array]:
        """Local minima of E*(phi, .) over the tip grid: (phi_rad, tip_rad) arrays.

        A grid point is a minimum when it is lower than both tip neighbours; these are
        the stable postures at that phi (to the grid resolution).
        """
        e = self.total
        inner = (e[1:-1] < e[:-2]) & (e[1:-1] <= e[2:]) & self.inner_stable[1:-1]
        ti, pi = np.nonzero(inner)
        return self.phi_rad[pi], self.tip_rad[ti + 1]


def _validate_grid(name: str, values: ArrayLike) -> Array:
    arr = validate_finite(name, values).ravel()
    if arr.size < 3:
        raise ModelInputError(f"{name} needs at least 3 grid values, got {arr.size}")
    if np.any(np.diff(arr) <= 0):
        raise ModelInputError(f"{name} must be strictly increasing")
    return arr


def grid_deg(low: float, high: float, step: float, name: str) -> Array:
    """Grid low..high (deg, inclusive) in steps of ``step`` deg, as rad."""
    for lbl, v in (("low", low), ("high", high), ("step", step)):
        if not np.isfinite(v):
            raise ModelInputError(f"{name} {lbl} must be finite, got {v!r}")
    if step <= 0:
        raise ModelInputError(f"{name} step must be > 0 deg, got {step:g}")
    if high <= low:
        raise ModelInputError(f"{name} range must have high > low, got [{low:g}, {high:g}] deg")
    count = int(np.floor((high - low) / step + 1e-9)) + 1
    if count > 100_000:
        raise ModelInputError(f"{name} grid would have {count} points; at most 100000")
    return np.radians(low + step * np.arange(count))


def energy_map(
    robot: Robot,
    phi_rad: ArrayLike,
    tip_rad: ArrayLike,
    *,
    progress: Callable[[int], object] | None = None,
    engine: str | None = None,
) -> EnergyMap:
    """Reduced energy map of ``robot`` on the grid phi_rad x tip_rad (see module docstring).

    Parameters
    ----------
    robot : Robot
    phi_rad : (P,) array
        Field directions (rad), strictly increasing, at least 3.
    tip_rad : (T,) array
        Tip angles (rad), strictly increasing, at least 3.
    progress : callable, optional
        Called with the number of tip rows finished (for progress bars).
    engine : str, optional
        ``"c"``, ``"numpy"`` or None (the default engine, see :mod:`amscr_ros.model.accel`);
        both give the same map.
    """
    phis = _validate_grid("map phi (rad)", phi_rad)
    tips = _validate_grid("map tip angle (rad)", tip_rad)
    name = resolve_engine(engine)
    kernel = MAP_KERNELS[name]
    n = robot.n
    check_map_budget(phis.size, tips.size, n, name)
    mu = robot.lam * robot.weights / n**2
    total, elastic, magnetic, stable = kernel(phis, tips, robot.psi, mu, progress)
    return EnergyMap(
        phis, tips, total, elastic, magnetic, stable, robot.params.energy_scale_j(n), robot
    )


MAP_WORKING_ARRAYS = {"c": 5, "numpy": 24}
"""(P, n) arrays of float64 each engine holds at once (states, tangents, temporaries)."""


def check_map_budget(npsi: int, ntip: int, n: int, engine: str) -> None:
    """Refuse a map whose memory or work is above the budget (:mod:`.budget`)."""
    outputs = npsi * ntip * (3 * 8 + 1)  # total, elastic, magnetic, inner_stable
    check_budget(
        f"an energy map of {ntip} x {npsi} points at n = {n}",
        memory_bytes=outputs + MAP_WORKING_ARRAYS[engine] * 8.0 * npsi * n,
        seconds=estimate_seconds("map", engine, npsi * ntip, max(n - 1, 1)),
        advice="a coarser grid (larger phi and tip steps) or fewer segments",
    )


MapKernel = Callable[
    [Array, Array, Array, Array, "Callable[[int], object] | None"],
    tuple[Array, Array, Array, NDArray[np.bool_]],
]


def _map_numpy(
    phis: Array,
    tips: Array,
    psi: Array,
    mu: Array,
    progress: Callable[[int], object] | None = None,
) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """The map's arrays (total, elastic, magnetic, inner_stable), each (T, P): numpy path.

    One batched Newton solve per tip row over all columns at once, rows warm-started by
    the exact tangent d theta / d theta_n (a first-order predictor); columns Newton does
    not settle go to the safe minimizer.
    """
    n = psi.size
    npsi, ntip = phis.size, tips.size
    alpha = phis[:, None] - psi[None, :]
    total = np.empty((ntip, npsi))
    elastic = np.empty((ntip, npsi))
    magnetic = np.empty((ntip, npsi))
    stable = np.zeros((ntip, npsi), dtype=bool)
    start = int(np.argmin(np.abs(tips)))
    ramp = np.arange(1, n + 1) / n
    done_rows = 0

    def solve_row(j: int, theta: Array) -> tuple[Array, Array]:
        nonlocal done_rows
        theta[:, -1] = tips[j]
        th, stable[j], el, mg, tangent = _solve_points(theta, alpha, mu)
        elastic[j], magnetic[j], total[j] = el, mg, el + mg
        done_rows += 1
        if progress is not None:
            progress(done_rows)
        return th, tangent

    first = np.tile(ramp * tips[start], (npsi, 1))
    th0, tan0 = solve_row(start, first)
    for direction in (1, -1):
        th, tangent = th0.copy(), tan0
        j = start + direction
        while 0 <= j < ntip:
            th = th + (tips[j] - tips[j - direction]) * tangent
            th, tangent = solve_row(j, th)
            j += direction
    return total, elastic, magnetic, stable


PERIOD_TOL_RAD = 1e-12
"""Columns whose field directions differ by whole turns to within this (rad) are one column:
the energy depends on phi only through cos(phi - psi - theta)."""

_C_ROWS_PER_CALL = 256
"""Rows per call of the compiled kernel (progress granularity; each call is one parallel
region: fewer calls, fewer barriers)."""

_MAP_RESYNC = 64
"""Rows after which the compiled kernel recomputes sin and cos instead of rotating them."""


def periodic_columns(phis: Array) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Group field directions that are the same modulo 2 pi.

    Returns the index of one representative per group (G,) and each column's group (P,).
    """
    two_pi = 2.0 * np.pi
    r = np.mod(phis, two_pi)
    r = np.where(r >= two_pi - PERIOD_TOL_RAD, r - two_pi, r)
    order = np.argsort(r, kind="stable")
    rs = r[order]
    first = np.concatenate([[True], np.diff(rs) > PERIOD_TOL_RAD])
    group = np.empty(phis.size, dtype=np.int64)
    group[order] = np.cumsum(first) - 1
    return order[first].astype(np.int64), group


def _map_c(
    phis: Array,
    tips: Array,
    psi: Array,
    mu: Array,
    progress: Callable[[int], object] | None = None,
) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """The map's arrays (total, elastic, magnetic, inner_stable): compiled kernel.

    The same continuation in the tip angle as :func:`_map_numpy`, column by column in
    SIMD blocks of columns on every core, with a second-order predictor (the exact
    tangent and its derivative, so that about one Newton step per point suffices), sin and
    cos carried from row to row by exact rotations, and each field direction modulo one
    turn computed once. Where a column's Newton does not settle (above the convexity
    limit, where the inner minimum followed ends), the kernel stops that column and the
    row is solved as :func:`_map_numpy` solves it (from its first-order prediction, the
    safe minimizer where Newton fails); the column then goes on from there. So both paths
    report the same inner minimum.
    """
    ck = compiled()
    n = psi.size
    if ck is None or n == 1:  # n = 1: nothing free, numpy is exact and instant
        return _map_numpy(phis, tips, psi, mu, progress)
    npsi, ntip = phis.size, tips.size
    reps, group = periodic_columns(phis)
    ncols = reps.size
    col_idx = np.argsort(group, kind="stable").astype(np.int64)
    col_ptr = np.zeros(ncols + 1, dtype=np.int64)
    np.cumsum(np.bincount(group, minlength=ncols), out=col_ptr[1:])
    alpha = np.ascontiguousarray(phis[reps][:, None] - psi[None, :])
    mu_c = np.ascontiguousarray(mu, dtype=np.float64)
    total = np.empty((ntip, npsi))
    elastic = np.empty((ntip, npsi))
    magnetic = np.empty((ntip, npsi))
    stable = np.zeros((ntip, npsi), dtype=bool)
    start = int(np.argmin(np.abs(tips)))
    theta = np.tile(np.arange(1, n + 1) / n * tips[start], (ncols, 1))
    dth = np.zeros_like(theta)
    d2th = np.zeros_like(theta)
    pos = np.zeros(ncols, dtype=np.int64)
    threads = default_threads()
    xtol = effective_xtol(_MAP_XTOL, n - 1)  # the numpy path's criterion (newton_columns)
    done_rows = 0

    def settle(part: NDArray[np.int64]) -> None:
        """Columns the kernel stopped: their row as the numpy path solves it, then on."""
        cols = np.flatnonzero(pos < part.size)
        r = pos[cols]
        tip = tips[part[r]]
        pred = theta[cols] + (tip - theta[cols, -1])[:, None] * dth[cols]
        pred[:, -1] = tip
        th, ok, el, mg, tangent = _solve_points(pred, alpha[cols], mu)
        for j, c in enumerate(cols):
            out = col_idx[col_ptr[c] : col_ptr[c + 1]]
            row = part[r[j]]
            total[row, out] = el[j] + mg[j]
            elastic[row, out] = el[j]
            magnetic[row, out] = mg[j]
            stable[row, out] = ok[j]
        theta[cols] = th
        dth[cols] = tangent
        d2th[cols] = _tip_curvature(th, alpha[cols], mu, tangent)
        pos[cols] += 1

    def march(rows: NDArray[np.int64]) -> None:
        nonlocal done_rows
        for k in range(0, rows.size, _C_ROWS_PER_CALL):
            part = np.ascontiguousarray(rows[k : k + _C_ROWS_PER_CALL], dtype=np.int64)
            pos[...] = 0
            while True:
                early = ck.map_rows(
                    theta, dth, d2th, alpha, mu_c, np.ascontiguousarray(tips[part]), part,
                    total, elastic, magnetic, stable, col_ptr, col_idx, pos,
                    xtol, _MAP_MAX_STEP, _MAP_MAX_ITER, _MAP_RESYNC, threads,
                )  # fmt: skip
                if not early:
                    break
                settle(part)
            done_rows += part.size
            if progress is not None:
                progress(done_rows)

    march(np.array([start], dtype=np.int64))
    saved = theta.copy(), dth.copy(), d2th.copy()
    march(np.arange(start + 1, ntip, dtype=np.int64))
    theta[...], dth[...], d2th[...] = saved
    march(np.arange(start - 1, -1, -1, dtype=np.int64))
    return total, elastic, magnetic, stable


MAP_KERNELS: dict[str, MapKernel] = {"numpy": _map_numpy, "c": _map_c}
"""The map's kernels by engine name (same arguments, same results)."""

_MAP_XTOL = 1e-10
_MAP_MAX_STEP = 0.5
_MAP_MAX_ITER = 6


def _solve_points(
    theta: Array, alpha: Array, mu: Array
) -> tuple[Array, NDArray[np.bool_], Array, Array, Array]:
    """Map points from predicted states (P, n), the tip held: the numpy path's rule.

    Newton (:func:`_newton_row`); the points it does not settle go to the safe minimizer.
    Returns states, inner stability (P,), elastic and magnetic energies (P,) and the tip
    tangents (P, n).
    """
    th, ok, el, mg, tangent = _newton_row(theta, alpha, mu)
    if not np.all(ok):
        bad = np.flatnonzero(~ok)
        res = minimize(theta[bad], alpha[bad], mu, n_free=theta.shape[1] - 1)
        th[bad] = res.theta
        ok[bad] = res.stable
        el[bad] = E.elastic_energy(th[bad])
        mg[bad] = E.magnetic_energy(th[bad], alpha[bad], mu)
        tangent[bad] = _tip_tangent(th[bad], alpha[bad], mu)
    return th, ok, el, mg, tangent


def _newton_row(
    theta: Array,
    alpha: Array,
    mu: Array,
    *,
    xtol: float = _MAP_XTOL,
    max_iter: int = _MAP_MAX_ITER,
) -> tuple[Array, NDArray[np.bool_], Array, Array, Array]:
    """Newton on the inner problem (tip held) for one row of the map.

    The column-wise kernel :func:`~amscr_ros.model.solver.newton_columns` with the tip
    held; from the same factorization come what the map needs: states (P, n), converged
    at a positive-definite inner Hessian (P,), elastic and magnetic energies (P,), and
    the tip tangent d theta / d theta_n = H_ff^-1 e_{n-1} (P, n) by back substitution on
    the LDL^T pivots. The energies use the phase before the last (sub-``xtol``) step:
    their error is second order in that step.
    """
    bsz, n = theta.shape
    if n == 1:
        el = 0.5 * theta[:, 0] ** 2
        mg = -mu[0] * np.cos(alpha[:, 0] - theta[:, 0])
        return theta.copy(), np.ones(bsz, dtype=bool), el, mg, np.ones_like(theta)
    k = n - 1
    mu_c = np.asarray(mu, dtype=np.float64)[:, None]
    cols = newton_columns(theta.T, alpha.T, mu_c, n_free=k, xtol=xtol, max_iter=max_iter)
    tt, d, co = cols.theta, cols.pivots, cols.cos
    diff = np.diff(tt, axis=0, prepend=0.0)
    el = 0.5 * np.einsum("ij,ij->j", diff, diff)
    mg = -np.einsum("ij,ij->j", np.broadcast_to(mu_c, co.shape), co)
    pd = np.all(d > 0.0, axis=0)
    tan = np.empty_like(tt)
    tan[k] = 1.0
    tan[k - 1] = 1.0 / np.where(d[k - 1] == 0.0, np.inf, d[k - 1])
    for i in range(k - 2, -1, -1):
        tan[i] = tan[i + 1] / d[i]
    tan[:k] = np.where(pd, tan[:k], 0.0)
    return np.ascontiguousarray(tt.T), cols.converged, el, mg, np.ascontiguousarray(tan.T)


def _tip_curvature(theta: Array, alpha: Array, mu: Array, tangent: Array) -> Array:
    """(P, n) d2 theta / d theta_n^2 of the inner minimizer (0 where H_ff is not PD).

    Differentiating H_ff u = e_{n-1} along the tip angle: H_ff u' = -mu sin(c) u^2
    (c = alpha - theta, free angles only); the tip's own entry is 0.
    """
    n = theta.shape[1]
    out = np.zeros_like(theta)
    if n == 1:
        return out
    k = n - 1
    c = alpha[:, :k] - theta[:, :k]
    hd = E.stiffness_diagonal(n)[:k] + mu[:k] * np.cos(c)
    x, pd = factor_and_solve(hd, -mu[:k] * np.sin(c) * tangent[:, :k] ** 2)
    out[:, :k] = np.where(pd[:, None], x, 0.0)
    return out


def _tip_tangent(theta: Array, alpha: Array, mu: Array) -> Array:
    """(P, n) d theta / d theta_n of the inner minimizer: H_ff^-1 e_{n-1} (last entry 1)."""
    n = theta.shape[1]
    out = np.zeros_like(theta)
    out[:, -1] = 1.0
    if n == 1:
        return out
    hd = E.hessian_diagonal(theta, alpha, mu)[:, : n - 1]
    rhs = np.zeros_like(hd)
    rhs[:, -1] = 1.0  # -H_{f,n} = +1 (off-diagonal -1)
    x, pd = factor_and_solve(hd, rhs)
    out[:, : n - 1] = np.where(pd[:, None], x, 0.0)
    return out


def trace_branch(
    emap: EnergyMap,
    *,
    direction: int = 1,
    start_tip_rad: float = 0.0,
    max_jump_rad: float | None = None,
) -> tuple[Array, Array, float]:
    """Follow a valley of the map from phi = 0 (or the nearest column) along phi.

    At each column the local minimum of E*(phi, .) nearest to the previous tip angle is
    taken, within ``max_jump_rad`` (default: 4 tip-grid steps); the valley ends where
    no such minimum remains (a snap, to the map's resolution). Returns the traced phi
    and tip angles (rad) and the phi where it ended (nan if it reached the map edge).
    This is how the reference analysis read workspaces off its maps.
    """
    e = emap.total
    dtip = float(np.min(np.diff(emap.tip_rad)))
    jump = 4.0 * dtip if max_jump_rad is None else float(max_jump_rad)
    is_min = np.zeros_like(e, dtype=bool)
    is_min[1:-1] = (e[1:-1] < e[:-2]) & (e[1:-1] <= e[2:]) & emap.inner_stable[1:-1]
    j = int(np.argmin(np.abs(emap.phi_rad)))
    step = 1 if direction > 0 else -1
    tip = start_tip_rad
    phis: list[float] = []
    tips: list[float] = []
    end = float("nan")
    while 0 <= j < emap.phi_rad.size:
        cand = np.flatnonzero(is_min[:, j])
        if cand.size == 0:
            end = float(emap.phi_rad[j])
            break
        vals = emap.tip_rad[cand]
        k = int(np.argmin(np.abs(vals - tip)))
        if abs(vals[k] - tip) > jump and phis:
            end = float(emap.phi_rad[j])
            break
        i = int(cand[k])
        tip = float(vals[k])
        # sub-grid minimum: vertex of the parabola through the three grid values
        y0, y1, y2 = e[i - 1, j], e[i, j], e[i + 1, j]
        den = y0 - 2.0 * y1 + y2
        refined = tip + (0.5 * (y0 - y2) / den * dtip if den > 0 else 0.0)
        phis.append(float(emap.phi_rad[j]))
        tips.append(refined)
        j += step
    return np.asarray(phis), np.asarray(tips), end
