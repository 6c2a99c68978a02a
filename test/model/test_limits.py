"""Analytic and continuum limits.

Zero field, linear theory, n = 1, buckling, convergence orders.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from amscr_ros.model import (
    DISCRETIZATIONS,
    Pattern,
    Robot,
    continuum,
    equilibrium,
    linalg,
    respond,
)
from amscr_ros.model import energy as E


@pytest.mark.parametrize("phi", [0.7, np.pi, -2.9, 40.0])
def test_zero_field_gives_straight(phi: float, ref) -> None:
    for disc in ("paper", "trapezoid"):
        shaped = Pattern("sinusoidal", 2.5)
        eq = equilibrium(Robot.from_lambda(0.0, pattern=shaped, discretization=disc), phi)
        assert eq.stable and np.all(eq.theta == 0.0)
        eq = equilibrium(Robot(pattern=shaped, discretization=disc), phi, magnitude_a_per_m=0.0)
        assert eq.stable and np.all(eq.theta == 0.0)
    res = respond(Robot(pattern=Pattern("linear", 1.5)), np.linspace(phi, phi + 3.0, 7), 0.0)
    assert np.all(res.theta == 0.0) and res.stable.all() and not res.events


@pytest.mark.parametrize(
    "pattern", [Pattern(), Pattern("linear", 1.5), Pattern.custom([0.3, -1.0, 2.0, 0.5])]
)
@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
def test_small_lambda_matches_discrete_linear_theory(
    pattern: Pattern, discretization: str, tol, ref
) -> None:
    """Lambda = 1e-3: K theta = mu sin(phi - psi) (linearized gradient), solved densely."""
    lam = 1e-3
    for n in (1, 10, 100):
        robot = Robot.from_lambda(lam, pattern=pattern, n=n, discretization=discretization)
        for phi in (1.0, -2.2, 3.0):
            eq = equilibrium(robot, phi)
            lin = np.linalg.solve(
                ref.dense_stiffness(n), ref.mu_of(robot) * np.sin(phi - robot.psi)
            )
            err = np.abs(eq.theta - lin).max() / np.abs(lin).max()
            assert err < tol.linear_theory_rel_per_lambda * lam * (n + 1) / (2 * n)


def test_small_lambda_matches_continuum_linear_solution(tol) -> None:
    """Theta'' = -Lambda sin(phi) (uniform psi): theta(s) = Lambda sin(phi) (s - s^2 / 2).

    The trapezoid rod reproduces the quadratic exactly at its nodes (up to the nonlinearity);
    the paper rod converges at first order.
    """
    lam, phi = 1e-3, 1.0
    exact = lambda s: lam * np.sin(phi) * (s - s**2 / 2)  # noqa: E731
    for n in (10, 100):
        robot = Robot.from_lambda(lam, n=n, discretization="trapezoid")
        eq = equilibrium(robot, phi)
        err = np.abs(eq.theta - exact(robot.s_nodes)).max() / np.abs(exact(1.0))
        assert err < tol.linear_theory_rel_per_lambda * lam * (n + 1) / (2 * n)
    errs = []
    for n in (100, 1000):
        robot = Robot.from_lambda(lam, n=n)
        eq = equilibrium(robot, phi)
        errs.append(np.abs(eq.theta - exact(robot.s_nodes)).max() / np.abs(exact(1.0)))
    assert errs[1] < 1.5 / 1000
    assert abs(np.log10(errs[0] / errs[1]) - 1.0) < tol.order_tol


@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
@pytest.mark.parametrize("lam", [0.5, 4.286, 30.0])
def test_single_segment_is_analytic(discretization: str, lam: float, tol, ref) -> None:
    """N = 1: theta = Lambda w sin(phi - theta - psi); unique for Lambda w < 1 (brentq)."""
    pattern = Pattern("linear", 0.8)
    robot = ref.robot_lam(lam, pattern=pattern, n=1, discretization=discretization)
    w, psi = robot.weights[0], robot.psi[0]
    for phi in (0.4, 2.0, -2.6, 3.0):
        eq = equilibrium(robot, phi)
        th = eq.theta[0]
        assert eq.stable and eq.converged
        assert abs(th - lam * w * np.sin(phi - th - psi)) < tol.n1_analytic * max(1.0, lam)
        assert 1.0 + lam * w * np.cos(phi - th - psi) > 0  # stable
        if lam * w < 1:
            f = lambda t, phi=phi: t - lam * w * np.sin(phi - t - psi)  # noqa: E731
            assert abs(th - brentq(f, -lam - 1, lam + 1, xtol=1e-15)) < tol.n1_analytic


@pytest.mark.parametrize("name", ["paper", "trapezoid"])
def test_buckling_lambda_converges_at_the_stated_order(name: str, tol, ref) -> None:
    ns = [20, 40, 80]
    vals = np.array([continuum.buckling_lambda(Robot(n=n, discretization=name)) for n in ns])
    errs = np.abs(vals - np.pi**2 / 4)
    orders = ref.observed_orders(ns, errs)
    assert np.all(np.abs(orders - DISCRETIZATIONS[name].order) < tol.order_tol), orders
    assert continuum.BUCKLING_LAMBDA_CONTINUUM == pytest.approx(np.pi**2 / 4, rel=1e-15)


@pytest.mark.parametrize("discretization", ["paper", "trapezoid"])
@pytest.mark.parametrize("n", [1, 2, 10, 60])
def test_buckling_lambda_is_where_the_straight_hessian_stops_being_positive_definite(
    discretization: str, n: int, tol, ref
) -> None:
    robot = Robot(n=n, discretization=discretization)
    straight = np.zeros((1, n))

    def pd(lam: float) -> bool:
        h = E.hessian_diagonal(straight, np.pi - robot.psi, lam * robot.weights / n**2)
        return bool(linalg.is_positive_definite(h)[0])

    lo, hi = 0.0, 20.0
    assert pd(lo) and not pd(hi)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if pd(mid) else (lo, mid)
    lam_c = continuum.buckling_lambda(robot)
    assert abs(lam_c - 0.5 * (lo + hi)) < tol.buckling_rel * lam_c
    # dense check: the smallest eigenvalue of the straight Hessian crosses 0 there
    assert ref.min_eig(straight[0], np.pi, robot, lam_c * (1 - 1e-6)) > 0
    assert ref.min_eig(straight[0], np.pi, robot, lam_c * (1 + 1e-6)) < 0


def test_solve_elastica_matches_independent_shooting(linear90: Robot, tol, ref) -> None:
    for phi in (np.radians(60), np.radians(-90)):
        sol = continuum.solve_elastica(linear90, phi)
        k0 = float(np.gradient(sol.theta, sol.s)[0])
        tip, _ = ref.shooting_elastica(linear90.lam, phi, linear90.pattern, k0 * 1.05)
        assert abs(sol.tip_rad - tip) < tol.elastica_vs_shooting
        assert sol.theta[0] == pytest.approx(0.0, abs=tol.exact)


@pytest.mark.parametrize("name", ["paper", "trapezoid"])
@pytest.mark.parametrize("phi_deg", [60.0, 120.0])
def test_discretizations_converge_to_the_elastica_at_their_order(
    name: str, phi_deg: float, linear90: Robot, tol, ref
) -> None:
    phi = np.radians(phi_deg)
    sol = continuum.solve_elastica(linear90, phi)
    ns = [20, 40, 80]
    tip_err, max_err = [], []
    for n in ns:
        robot = linear90.with_(n=n, discretization=name)
        eq = equilibrium(robot, phi)
        assert eq.stable
        tip_err.append(abs(eq.tip_rad - sol.tip_rad))
        max_err.append(np.abs(eq.theta - sol(robot.s_nodes)).max())
    order = DISCRETIZATIONS[name].order
    for errs in (tip_err, max_err):
        orders = ref.observed_orders(ns, errs)
        assert np.all(np.abs(orders - order) < tol.order_tol), (name, orders)


@pytest.mark.parametrize("name", ["paper", "trapezoid"])
def test_convergence_study_all_patterns(name: str, tol, ref) -> None:
    """Study: every named pattern at psi_tip = 90 deg, three field directions, n = 20 .. 640."""
    ns = [20, 40, 80, 160, 320, 640]
    for pattern in ("uniform", "linear", "square", "exponential", "sinusoidal"):
        base = Robot(pattern=Pattern(pattern, float(np.radians(90))))
        for phi in np.radians([45.0, 100.0, -130.0]):
            sol = continuum.solve_elastica(base, phi, guess_n=800)
            if name == "paper" and abs(np.gradient(sol.theta, sol.s)[0]) < 0.1:
                # the paper rod's first-order term is proportional to the clamp moment theta'(0);
                # where it (nearly) vanishes (sinusoidal at 45 deg: -0.014) the order is erratic
                continue
            # max-norm over the nodes (the tip error alone can cross zero for some patterns)
            errs = []
            for n in ns:
                robot = base.with_(n=n, discretization=name)
                errs.append(np.abs(equilibrium(robot, phi).theta - sol(robot.s_nodes)).max())
            orders = ref.observed_orders(ns, errs)
            assert np.all(np.abs(orders - DISCRETIZATIONS[name].order) < tol.order_tol), (
                pattern,
                phi,
                orders,
            )
