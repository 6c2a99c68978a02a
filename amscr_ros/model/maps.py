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

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.model import energy as E
from amscr_ros.model.errors import ModelInputError, validate_finite
from amscr_ros.model.linalg import factor_and_solve
from amscr_ros.model.robot import Robot
from amscr_ros.model.solver import minimize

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


def energy_map(robot: Robot, phi_rad: ArrayLike, tip_rad: ArrayLike, *, progress: object = None) -> EnergyMap:
    """Reduced energy map of ``robot`` on the grid phi_rad x tip_rad (see module docstring).

    Parameters
    ----------
    progress : callable, optional
        Called with the number of tip rows finished (for progress bars).
    """
    phis = _validate_grid("map phi (rad)", phi_rad)
    tips = _validate_grid("map tip angle (rad)", tip_rad)
    n = robot.n
    npsi, ntip = phis.size, tips.size
    alpha = phis[:, None] - robot.psi[None, :]
    mu = robot.lam * robot.weights / n**2
    total = np.empty((ntip, npsi))
    elastic = np.empty((ntip, npsi))
    magnetic = np.empty((ntip, npsi))
    stable = np.zeros((ntip, npsi), dtype=bool)
    start = int(np.argmin(np.abs(tips)))
    ramp = np.arange(1, n + 1) / n
    done_rows = 0

    def solve_row(j: int, theta: Array) -> Array:
        nonlocal done_rows
        theta[:, -1] = tips[j]
        res = minimize(theta, alpha, mu, n_free=n - 1)
        th = res.theta
        el = E.elastic_energy(th)
        mg = E.magnetic_energy(th, alpha, mu)
        elastic[j], magnetic[j], total[j] = el, mg, el + mg
        stable[j] = res.stable
        done_rows += 1
        if progress is not None:
            progress(done_rows)  # type: ignore[operator]
        return th

    first = np.tile(ramp * tips[start], (npsi, 1))
    th0 = solve_row(start, first)
    for direction in (1, -1):
        th = th0.copy()
        j = start + direction
        while 0 <= j < ntip:
            dtip = tips[j] - tips[j - direction]
            th = th + dtip * _tip_tangent(th, alpha, mu)
            th = solve_row(j, th)
            j += direction
    return EnergyMap(phis, tips, total, elastic, magnetic, stable, robot.params.energy_scale_j(n), robot)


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
