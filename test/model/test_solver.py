"""Equilibrium solvers.

Zero gradient, positive-definite Hessian, the saddle at phi = pi, n_free.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize as sp_minimize

from amscr_ros.model import Pattern, Robot, equilibrium, solver
from amscr_ros.model.continuum import buckling_lambda


@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
@pytest.mark.parametrize("n", [1, 3, 10, 40])
def test_minimize_reaches_stable_equilibria(discretization: str, n: int, tol, ref) -> None:
    rng = np.random.default_rng(n)
    robot = Robot(
        pattern=Pattern.custom(rng.uniform(-2, 2, 5)), n=n, discretization=discretization
    )
    b = 24
    lam = rng.uniform(0.5, 15.0, size=b)
    phi = rng.uniform(-2 * np.pi, 2 * np.pi, size=b)
    theta0 = rng.uniform(-2.0, 2.0, size=(b, n))
    alpha = phi[:, None] - robot.psi[None, :]
    mu = lam[:, None] * robot.weights[None, :] / n**2
    res = solver.minimize(theta0, alpha, mu)
    assert res.theta.shape == (b, n)
    assert res.success, res.messages()
    assert np.all(np.isfinite(res.theta))
    assert np.all(ref.relative_gradient(res.theta, phi, robot, lam) < tol.gradient_rel)
    for j in range(b):
        assert ref.min_eig(res.theta[j], phi[j], robot, lam[j]) > 0
    # a batch member does not depend on its neighbours
    one = solver.minimize(theta0[3:4], alpha[3], mu[3])
    np.testing.assert_allclose(one.theta[0], res.theta[3], rtol=0, atol=tol.round_off)


@pytest.mark.parametrize("phi_deg", [0.0, 37.0, 120.0, -150.0, 179.0, 200.0, 355.0])
@pytest.mark.parametrize(
    "pattern",
    [
        Pattern(),
        Pattern("linear", float(np.radians(90))),
        Pattern("exponential", float(np.radians(-140))),
    ],
)
def test_equilibrium_zero_gradient_and_stable(phi_deg: float, pattern: Pattern, tol, ref) -> None:
    robot = Robot(pattern=pattern)
    phi = np.radians(phi_deg)
    eq = equilibrium(robot, phi)
    assert eq.converged and eq.stable, eq.message
    assert ref.relative_gradient(eq.theta, phi, robot)[0] < tol.gradient_rel
    lam_min = ref.min_eig(eq.theta, phi, robot)
    assert lam_min > 0
    np.testing.assert_allclose(eq.margin, lam_min, rtol=0, atol=tol.eig_abs)
    assert eq.tip_rad == eq.theta[-1]
    np.testing.assert_allclose(
        eq.energy, ref.naive_energy(eq.theta, phi, robot.psi, ref.mu_of(robot)), rtol=tol.exact
    )


@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
@pytest.mark.parametrize("n", [1, 2, 3, 10, 50])
@pytest.mark.parametrize("factor", [1.001, 1.1, 2.0, 5.0, 40.0])
def test_straight_saddle_at_phi_pi_relaxes_to_positive_buckled_state(
    discretization: str, n: int, factor: float, tol, ref
) -> None:
    _check_saddle_relaxation(discretization, n, factor, np.pi, tol, ref)


@pytest.mark.parametrize("phi", [3 * np.pi, -np.pi, -3 * np.pi, 21 * np.pi])
def test_straight_saddle_at_other_odd_multiples_of_pi(phi: float, tol, ref) -> None:
    """The field behind the robot, written as -pi, 3 pi, ...: the same saddle, the same answer."""
    _check_saddle_relaxation("paper", 10, 2.0, phi, tol, ref)
    np.testing.assert_allclose(
        equilibrium(Robot(), phi).theta,
        equilibrium(Robot(), np.pi).theta,
        rtol=0,
        atol=tol.round_off,
    )


def _check_saddle_relaxation(
    discretization: str, n: int, factor: float, phi: float, tol, ref
) -> None:
    """Uniform robot, field behind it, Lambda above the buckling threshold.

    The straight rod is a saddle (an equilibrium with an indefinite Hessian); equilibrium()
    must leave it toward a positive tip angle, the same way every time.
    """
    lam_c = buckling_lambda(Robot(n=n, discretization=discretization))
    robot = ref.robot_lam(factor * lam_c, n=n, discretization=discretization)
    straight = np.zeros(n)
    assert (
        ref.relative_gradient(straight, phi, robot)[0] < 1e-14
    )  # an equilibrium (sin pi ~ 0) ...
    assert ref.min_eig(straight, phi, robot) < 0  # ... and a saddle
    eq = equilibrium(robot, phi)
    assert eq.stable and eq.converged, eq.message
    assert eq.tip_rad > 0
    assert ref.min_eig(eq.theta, phi, robot) > 0
    assert ref.relative_gradient(eq.theta, phi, robot)[0] < tol.gradient_rel
    again = equilibrium(robot, phi)
    np.testing.assert_array_equal(again.theta, eq.theta)
    # from an explicitly straight start too
    np.testing.assert_array_equal(equilibrium(robot, phi, theta0=straight).theta, eq.theta)


@pytest.mark.parametrize(
    ("n", "psi_tip", "phi"),
    [(500, 0.0, np.pi), (1000, 0.0, 3.0), (2000, 0.0, np.pi), (2000, 1.0, -2.0)],
)
def test_equilibrium_large_n_next_to_the_saddle(
    n: int, psi_tip: float, phi: float, tol, ref
) -> None:
    """Long rods relaxed from straight next to phi = pi: soft modes ~ 1/n^2 must not stall."""
    robot = Robot(n=n, pattern=Pattern("linear", psi_tip) if psi_tip else Pattern())
    eq = equilibrium(robot, phi)
    assert eq.converged and eq.stable, eq.message
    assert abs(eq.tip_rad) > 1.5
    assert ref.relative_gradient(eq.theta, phi, robot)[0] < tol.gradient_rel


@pytest.mark.parametrize("k", [1, 4, 9])
def test_n_free_holds_the_tail_and_minimizes_the_rest(k: int, tol, ref) -> None:
    rng = np.random.default_rng(k)
    robot = Robot(pattern=Pattern("square", 2.0))
    n = robot.n
    phi = 2.4
    mu = ref.mu_of(robot)
    theta0 = np.linspace(0, 1.7, n + 1)[1:] + 0.2 * rng.normal(size=n)
    res = solver.minimize(theta0[None, :], phi - robot.psi, mu, n_free=k)
    th = res.theta[0]
    np.testing.assert_array_equal(th[k:], theta0[k:])
    assert res.success
    # independent: scipy on the k free angles
    tail = theta0[k:]

    def f(x: np.ndarray) -> float:
        return ref.naive_energy(np.concatenate([x, tail]), phi, robot.psi, mu)

    def jac(x: np.ndarray) -> np.ndarray:
        full = np.concatenate([x, tail])
        return (ref.dense_stiffness(n) @ full - mu * np.sin(phi - full - robot.psi))[:k]

    def hess(x: np.ndarray) -> np.ndarray:
        return ref.dense_hessian_ref(np.concatenate([x, tail]), phi, robot)[:k, :k]

    sp = sp_minimize(
        f, th[:k] + 0.05, jac=jac, hess=hess, method="trust-exact", options={"gtol": 1e-13}
    )
    np.testing.assert_allclose(th[:k], sp.x, rtol=0, atol=tol.minimize_vs_scipy)
    g = ref.dense_stiffness(n) @ th - mu * np.sin(phi - th - robot.psi)
    assert np.abs(g[:k]).max() < tol.gradient_rel
    # stability verdict refers to the free block
    block = ref.dense_hessian_ref(th, phi, robot)[:k, :k]
    assert np.linalg.eigvalsh(block)[0] > 0


def test_n_free_zero_moves_nothing(ref) -> None:
    robot = Robot()
    theta0 = np.linspace(0.1, 1.0, robot.n)[None, :]
    res = solver.minimize(theta0, 1.0 - robot.psi, ref.mu_of(robot), n_free=0)
    np.testing.assert_array_equal(res.theta, theta0)


def test_minimize_iteration_cap_from_straight(robot: Robot, tol, ref) -> None:
    """Work cap (like scipy's nfev < 40): default robot, random phi, straight start."""
    rng = np.random.default_rng(42)
    phi = rng.uniform(-2 * np.pi, 2 * np.pi, 200)
    res = solver.minimize(
        np.zeros((phi.size, robot.n)), phi[:, None] - robot.psi, ref.mu_of(robot)
    )
    assert res.success
    assert res.iterations.max() < tol.max_minimize_iterations
    res_pi = solver.minimize(np.zeros((1, robot.n)), np.pi - robot.psi, ref.mu_of(robot))
    assert res_pi.success and res_pi.iterations[0] < tol.max_minimize_iterations


def test_newton_correct_converges_quadratically_from_a_prediction(robot: Robot, tol, ref) -> None:
    phi = 1.1
    eq = equilibrium(robot, phi)
    res = solver.newton_correct(eq.theta[None, :] + 1e-2, phi - robot.psi, ref.mu_of(robot))
    assert res.success and res.iterations[0] <= 6
    np.testing.assert_allclose(res.theta[0], eq.theta, rtol=0, atol=tol.round_off)
