"""Energy kernels against naive references: finite differences, explicit loops, dense matrices."""

from __future__ import annotations

import numpy as np
import pytest

from amscr_ros.model import Pattern, Robot
from amscr_ros.model import energy as E


def _random_case(rng: np.random.Generator, n: int, discretization: str, batch: int):
    robot = Robot(
        pattern=Pattern.custom(rng.uniform(-2.0, 2.0, size=6)), n=n, discretization=discretization
    )
    lam = rng.uniform(0.5, 20.0)
    theta = rng.uniform(-4.0, 4.0, size=(batch, n))
    phi = rng.uniform(-7.0, 7.0, size=(batch, 1))
    alpha = phi - robot.psi[None, :]
    mu = lam * robot.weights / n**2
    return robot, theta, alpha, mu


@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
@pytest.mark.parametrize("n", [1, 2, 7, 16])
def test_gradient_matches_central_differences(discretization: str, n: int, tol, ref) -> None:
    rng = np.random.default_rng(100 + n)
    _, theta, alpha, mu = _random_case(rng, n, discretization, batch=5)
    g = E.gradient(theta, alpha, mu)
    g_fd = ref.fd_gradient(theta, alpha, mu, tol.fd_step)
    assert g.shape == theta.shape
    np.testing.assert_array_less(np.abs(g - g_fd), tol.fd_gradient_rel * (1 + np.abs(g)))
    g2, h2 = E.gradient_and_hessian(theta, alpha, mu)
    np.testing.assert_array_equal(g2, g)
    np.testing.assert_array_equal(h2, E.hessian_diagonal(theta, alpha, mu))


@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
@pytest.mark.parametrize("n", [1, 2, 6])
def test_hessian_matches_central_differences(discretization: str, n: int, tol, ref) -> None:
    rng = np.random.default_rng(200 + n)
    _, theta, alpha, mu = _random_case(rng, n, discretization, batch=3)
    dense = E.dense_hessian(theta, alpha, mu)
    h_fd = ref.fd_hessian(theta, alpha, mu, 1e-4)
    assert dense.shape == (3, n, n)
    # second differences of the energy: truncation h^2 e'''' ~ 1e-7, round-off eps / h^2 ~ 1e-8
    np.testing.assert_array_less(
        np.abs(dense - h_fd), 1e3 * tol.fd_hessian_rel * (1 + np.abs(dense))
    )
    # and the Hessian is the Jacobian of the gradient (central differences, step fd_step)
    for i in range(n):
        tp, tm = theta.copy(), theta.copy()
        tp[:, i] += tol.fd_step
        tm[:, i] -= tol.fd_step
        col = (E.gradient(tp, alpha, mu) - E.gradient(tm, alpha, mu)) / (2 * tol.fd_step)
        np.testing.assert_array_less(
            np.abs(dense[:, :, i] - col), tol.fd_hessian_rel * (1 + np.abs(col))
        )
    # the tridiagonal diagonal returned by gradient_and_hessian is the dense diagonal
    _, hd = E.gradient_and_hessian(theta, alpha, mu)
    np.testing.assert_array_equal(hd, np.diagonal(dense, axis1=1, axis2=2))


def test_dense_hessian_is_model_formula(tol, ref) -> None:
    rng = np.random.default_rng(7)
    for disc in ("paper", "trapezoid"):
        robot = Robot(pattern=Pattern("sinusoidal", 1.3), n=9, discretization=disc)
        theta = rng.uniform(-3, 3, size=9)
        phi = 2.2
        dense = E.dense_hessian(theta[None], phi - robot.psi, ref.mu_of(robot))[0]
        np.testing.assert_allclose(
            dense, ref.dense_hessian_ref(theta, phi, robot), rtol=0, atol=1e-14
        )


def test_weights_of_both_discretizations_enter_the_magnetic_term(tol, ref) -> None:
    """The gradient of the trapezoid rod sees half the magnetic torque on the last node."""
    n = 5
    paper, trap = Robot(n=n), Robot(n=n, discretization="trapezoid")
    np.testing.assert_array_equal(paper.weights, np.ones(n))
    np.testing.assert_array_equal(trap.weights, [1, 1, 1, 1, 0.5])
    theta = np.zeros((1, n))
    for robot in (paper, trap):
        g = E.gradient(theta, np.pi / 2 - robot.psi, ref.mu_of(robot, 4.0))
        np.testing.assert_allclose(g[0], -4.0 * robot.weights / n**2, rtol=1e-15)


@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
def test_elastic_plus_magnetic_is_total_and_naive(discretization: str, tol, ref) -> None:
    rng = np.random.default_rng(11)
    robot, theta, alpha, mu = _random_case(rng, 12, discretization, batch=8)
    el = E.elastic_energy(theta)
    mg = E.magnetic_energy(theta, alpha, mu)
    tot = E.total_energy(theta, alpha, mu)
    assert el.shape == mg.shape == tot.shape == (8,)
    np.testing.assert_allclose(el + mg, tot, rtol=tol.energy_split_rel)
    phis = alpha[:, 0] + robot.psi[0]
    naive = [ref.naive_energy(theta[b], phis[b], robot.psi, mu) for b in range(8)]
    np.testing.assert_allclose(tot, naive, rtol=tol.energy_split_rel, atol=tol.energy_split_rel)
    k = ref.dense_stiffness(12)
    np.testing.assert_allclose(el, 0.5 * np.einsum("bi,ij,bj->b", theta, k, theta), rtol=1e-12)
    assert np.all(el >= 0)


def test_batched_shapes_broadcast_like_a_loop(tol) -> None:
    """(B, n) states with (n,) or (B, n) phases and weights, and extra leading axes."""
    rng = np.random.default_rng(5)
    n, b = 6, 4
    theta = rng.uniform(-2, 2, size=(b, n))
    alpha_b = rng.uniform(-4, 4, size=(b, n))
    mu_b = rng.uniform(0.0, 0.3, size=(b, n))
    g = E.gradient(theta, alpha_b, mu_b)
    h = E.hessian_diagonal(theta, alpha_b, mu_b)
    e = E.total_energy(theta, alpha_b, mu_b)
    for i in range(b):
        np.testing.assert_array_equal(E.gradient(theta[i : i + 1], alpha_b[i], mu_b[i])[0], g[i])
        np.testing.assert_array_equal(
            E.hessian_diagonal(theta[i : i + 1], alpha_b[i], mu_b[i])[0], h[i]
        )
        np.testing.assert_allclose(
            E.total_energy(theta[i : i + 1], alpha_b[i], mu_b[i])[0], e[i], rtol=1e-15
        )
    # a (C, B, n) stack gives the same rows
    stack = np.stack([theta, theta[::-1]])
    g3 = E.gradient(stack, alpha_b, mu_b)
    assert g3.shape == (2, b, n)
    np.testing.assert_array_equal(g3[0], g)
    assert E.dense_hessian(stack, alpha_b, mu_b).shape == (2, b, n, n)
