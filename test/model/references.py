"""Naive, independent references for the physics-core tests.

Everything here is written from model.md, not from amscr_ros.model's internals: dense
matrices, finite differences, scipy.optimize / scipy.integrate. Only the energy
*functions* of amscr_ros.model.energy are called where a reference must evaluate the
model being tested (finite differences of total_energy, the fold system of the brief).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp
from scipy.optimize import minimize as sp_minimize
from scipy.optimize import root, root_scalar

from amscr_ros.model import Robot, RobotParams
from amscr_ros.model import energy as E

Array = NDArray[np.float64]

SOFT = RobotParams(youngs_modulus_pa=3.0e4)
"""A 100x softer rod: reaches Lambda = 1e4 with M ~ 1e6 A/m.

The default geometry caps M at 1e8.
"""


def robot_lam(lam: float, **kw: object) -> Robot:
    """A robot of the soft geometry whose Lambda is ``lam`` (any value in 0 .. 1e6)."""
    return Robot.from_lambda(lam, params=SOFT, **kw)


def mu_of(robot: Robot, lam: float | None = None) -> Array:
    """(n,) Lambda w_i / n^2 (model.md)."""
    lam = robot.lam if lam is None else lam
    return lam * robot.weights / robot.n**2


def dense_stiffness(n: int) -> Array:
    """K: 2 on the diagonal, 1 in the last entry, -1 beside it (model.md)."""
    k = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    k[-1, -1] = 1.0
    return k


def naive_energy(theta: Array, phi: float, psi: Array, mu: Array) -> float:
    """e(theta) of model.md, with an explicit loop over segments."""
    e_el, e_mag, prev = 0.0, 0.0, 0.0
    for i, th in enumerate(theta):
        e_el += 0.5 * (th - prev) ** 2
        e_mag -= mu[i] * np.cos(phi - th - psi[i])
        prev = th
    return e_el + e_mag


def fd_gradient(theta: Array, alpha: Array, mu: Array, h: float) -> Array:
    """(B, n) central differences of energy.total_energy."""
    g = np.empty_like(theta)
    for i in range(theta.shape[-1]):
        tp, tm = theta.copy(), theta.copy()
        tp[..., i] += h
        tm[..., i] -= h
        g[..., i] = (E.total_energy(tp, alpha, mu) - E.total_energy(tm, alpha, mu)) / (2 * h)
    return g


def fd_hessian(theta: Array, alpha: Array, mu: Array, h: float) -> Array:
    """(B, n, n) central second differences of energy.total_energy."""
    n = theta.shape[-1]
    out = np.empty(theta.shape + (n,))
    f = E.total_energy
    for i in range(n):
        for j in range(n):

            def at(di: float, dj: float, i: int = i, j: int = j) -> Array:
                t = theta.copy()
                t[..., i] += di
                t[..., j] += dj
                return f(t, alpha, mu)

            out[..., i, j] = (at(h, h) - at(h, -h) - at(-h, h) + at(-h, -h)) / (4 * h * h)
    return out


def relative_gradient(
    theta: Array, phi: Array | float, robot: Robot, lam: Array | float | None = None
) -> Array:
    """(B,) |g|_inf / (|K theta|_inf + max mu): zero at an equilibrium, scale-free."""
    theta = np.atleast_2d(theta)
    lam_arr = np.asarray(robot.lam if lam is None else lam, dtype=float)
    phi_arr = np.asarray(phi, dtype=float)
    alpha = phi_arr.reshape(-1, 1) - robot.psi[None, :]
    mu = lam_arr.reshape(-1, 1) * robot.weights[None, :] / robot.n**2
    k = dense_stiffness(robot.n)
    g = theta @ k.T - mu * np.sin(alpha - theta)
    scale = np.max(np.abs(theta @ k.T), axis=1) + np.max(np.abs(mu), axis=1) + 1e-300
    return np.max(np.abs(g), axis=1) / scale


def dense_hessian_ref(theta: Array, phi: float, robot: Robot, lam: float | None = None) -> Array:
    """(n, n) K + diag(mu cos(phi - theta - psi)) from model.md."""
    mu = mu_of(robot, lam)
    return dense_stiffness(robot.n) + np.diag(mu * np.cos(phi - theta - robot.psi))


def min_eig(theta: Array, phi: float, robot: Robot, lam: float | None = None) -> float:
    """Smallest eigenvalue of the dense Hessian."""
    return float(np.linalg.eigvalsh(dense_hessian_ref(theta, phi, robot, lam))[0])


def fold(
    robot: Robot, theta0: Array, phi0: float, lam: float | None = None
) -> tuple[float, Array, float]:
    """Fold of the branch through (theta0, phi0).

    Solves g = 0, H v = 0, |v| = 1 for (theta, v, phi). Returns (phi_fold, theta_fold,
    residual). Started from the last stable state before the snap with v the eigenvector of
    its smallest Hessian eigenvalue.
    """
    n = robot.n
    psi = robot.psi
    mu = mu_of(robot, lam)
    w, v = np.linalg.eigh(E.dense_hessian(theta0[None, :], phi0 - psi, mu)[0])
    v0 = v[:, 0] * np.sign(v[-1, 0])

    def residual(x: Array) -> Array:
        th, vv, ph = x[:n], x[n : 2 * n], x[-1]
        g, _ = E.gradient_and_hessian(th[None, :], ph - psi, mu)
        hd = E.dense_hessian(th[None, :], ph - psi, mu)[0]
        return np.concatenate([g[0], hd @ vv, [vv @ vv - 1.0]])

    sol = root(
        residual, np.concatenate([theta0, v0, [phi0]]), method="hybr", options={"xtol": 1e-13}
    )
    res = float(np.max(np.abs(residual(sol.x))))
    return float(sol.x[-1]), sol.x[:n].copy(), res


def shooting_elastica(
    lam: float, phi: float, psi: Callable[[Array], Array], k0: float
) -> tuple[float, float]:
    """Continuum elastica by shooting; returns (theta(1), theta'(0)).

    theta'' = -lam sin(phi - theta - psi(s)), theta(0) = 0, theta'(1) = 0, from the initial
    slope guess ``k0``.
    """

    def end(k: float) -> tuple[float, float]:
        sol = solve_ivp(
            lambda s, y: [y[1], -lam * np.sin(phi - y[0] - psi(np.asarray(s)))],
            (0.0, 1.0),
            [0.0, k],
            method="DOP853",
            rtol=1e-12,
            atol=1e-13,
        )
        return float(sol.y[0, -1]), float(sol.y[1, -1])

    out = root_scalar(
        lambda k: end(k)[1], x0=k0, x1=k0 * (1 + 1e-3) + 1e-6, method="secant", xtol=1e-14
    )
    if not out.converged:  # pragma: no cover
        raise RuntimeError("shooting did not converge")
    return end(out.root)[0], float(out.root)


def constrained_min(
    robot: Robot, phi: float, tip: float, rng: np.random.Generator, starts: int = 4
) -> float:
    """E*(phi, tip): scipy.optimize.minimize over theta_1..n-1 with theta_n = tip.

    The lowest of several starts (straight ramp, then random perturbations).
    """
    n = robot.n
    mu = mu_of(robot)
    psi = robot.psi
    k = dense_stiffness(n)

    def full(x: Array) -> Array:
        return np.append(x, tip)

    def f(x: Array) -> float:
        return naive_energy(full(x), phi, psi, mu)

    def jac(x: Array) -> Array:
        th = full(x)
        return (k @ th - mu * np.sin(phi - th - psi))[:-1]

    ramp = tip * np.arange(1, n) / n
    best = np.inf
    for j in range(starts):
        x0 = ramp if j == 0 else ramp + rng.normal(scale=1.0, size=n - 1)
        res = sp_minimize(
            f, x0, jac=jac, method="BFGS", options={"gtol": 1e-12, "maxiter": 10_000}
        )
        best = min(best, float(res.fun))
    return best


def observed_orders(ns: Array, errs: Array) -> Array:
    """log2 of successive error ratios for n doubling."""
    ns, errs = np.asarray(ns, float), np.asarray(errs, float)
    return np.log(errs[:-1] / errs[1:]) / np.log(ns[1:] / ns[:-1])
