"""Continuum references: the elastica boundary-value problem and the buckling threshold.

The continuum limit of both discretizations is
``theta'' + Lambda sin(phi - theta - psi(s)) = 0, theta(0) = 0, theta'(1) = 0``
(s = l / L). :func:`solve_elastica` solves it with :func:`scipy.integrate.solve_bvp` from
a fine discrete solution as the initial guess; the tests measure the convergence order of
each discretization against it. :func:`continuum_extreme` extrapolates theta_max of the
second-order discretization (Richardson) for the accuracy-against-cost benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_bvp

from amscr_ros.model.errors import ModelError
from amscr_ros.model.response import equilibrium
from amscr_ros.model.robot import Robot
from amscr_ros.model.workspace import workspace

Array = NDArray[np.float64]

BUCKLING_LAMBDA_CONTINUUM = float(np.pi**2 / 4.0)
"""Lambda at which the straight uniform robot buckles with the field behind it (phi = pi)."""


@dataclass(frozen=True)
class ElasticaSolution:
    """Continuum equilibrium: theta(s) on a mesh, with its tip angle (rad)."""

    s: Array
    theta: Array
    tip_rad: float
    max_residual: float

    def __call__(self, s: Array) -> Array:
        return np.interp(s, self.s, self.theta)


def solve_elastica(
    robot: Robot, phi_rad: float, *, tol: float = 1e-10, guess_n: int = 400
) -> ElasticaSolution:
    """Continuum equilibrium on the branch of the discrete one reached from straight.

    The discrete ``trapezoid`` solution with ``guess_n`` nodes (relaxed from straight at
    ``phi_rad``) seeds the collocation solver, so both describe the same branch.
    """
    lam = robot.lam
    pattern = robot.pattern
    fine = robot.with_(n=guess_n, discretization="trapezoid")
    eq = equilibrium(fine, phi_rad)
    s0 = np.concatenate([[0.0], fine.s_nodes])
    th0 = np.concatenate([[0.0], eq.theta])
    dth0 = np.gradient(th0, s0)

    def rhs(s: Array, y: Array) -> Array:
        return np.vstack([y[1], -lam * np.sin(phi_rad - y[0] - pattern(s))])

    def bc(ya: Array, yb: Array) -> Array:
        return np.array([ya[0], yb[1]])

    sol = solve_bvp(rhs, bc, s0, np.vstack([th0, dth0]), tol=tol, max_nodes=200_000)
    if not sol.success:
        raise ModelError(f"continuum reference did not converge: {sol.message}")
    s = np.linspace(0.0, 1.0, 4001)
    return ElasticaSolution(
        s, sol.sol(s)[0], float(sol.sol(1.0)[0]), float(np.max(sol.rms_residuals))
    )


def buckling_lambda(robot: Robot) -> float:
    """Lambda at which the straight robot at phi = pi loses stability (uniform pattern).

    At theta = 0 and phi = pi the Hessian is K - (Lambda / n^2) diag(w); it stops being
    positive definite at Lambda = n^2 lambda_min(W^-1/2 K W^-1/2).
    """
    from amscr_ros.model.energy import stiffness_diagonal

    n = robot.n
    k = np.diag(stiffness_diagonal(n)) - np.eye(n, k=1) - np.eye(n, k=-1)
    wm = 1.0 / np.sqrt(robot.weights)
    sym = k * wm[:, None] * wm[None, :]
    return float(n * n * np.linalg.eigvalsh(sym)[0])


def continuum_extreme(robot: Robot, *, n_levels: tuple[int, ...] = (640, 1280)) -> float:
    """theta_max+ of the continuum, by Richardson extrapolation of ``trapezoid`` (order 2)."""
    vals = [workspace(robot.with_(n=n, discretization="trapezoid")).max_plus for n in n_levels]
    n1, n2 = n_levels[-2], n_levels[-1]
    r = (n2 / n1) ** 2
    return float((r * vals[-1] - vals[-2]) / (r - 1.0))
