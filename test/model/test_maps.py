"""Reduced energy maps E*(phi, theta_n).

Against direct constrained minimization and against the stable equilibria of the response.
"""

from __future__ import annotations

import numpy as np
import pytest

from amscr_ros.model import Robot, convexity_limit, energy_map, equilibrium, respond, sweep_path

PHI_STEP_DEG, TIP_STEP_DEG = 30.0, 5.0


@pytest.fixture(scope="module")
def coarse(robot: Robot):
    phis = np.radians(np.arange(-360.0, 360.0 + 1e-9, PHI_STEP_DEG))
    tips = np.radians(np.arange(-360.0, 360.0 + 1e-9, TIP_STEP_DEG))
    return energy_map(robot, phis, tips)


def test_map_equals_direct_constrained_minimization(coarse, robot: Robot, tol, ref) -> None:
    rng = np.random.default_rng(2024)
    m = coarse
    assert m.total.shape == (m.tip_rad.size, m.phi_rad.size)
    for _ in range(10):
        i, j = int(rng.integers(m.tip_rad.size)), int(rng.integers(m.phi_rad.size))
        direct = ref.constrained_min(robot, m.phi_rad[j], m.tip_rad[i], rng)
        assert m.total[i, j] == pytest.approx(direct, abs=tol.map_energy_abs), (i, j)
    np.testing.assert_allclose(m.elastic + m.magnetic, m.total, rtol=0, atol=tol.exact)
    assert np.all(m.elastic >= 0)
    assert m.energy_scale_j == pytest.approx(
        robot.params.bending_stiffness_n_m2 * robot.n / robot.params.free_length_m, rel=1e-15
    )


def test_map_at_an_equilibrium_tip_is_its_energy(robot: Robot, tol, ref) -> None:
    """E*(phi, tip of a stable equilibrium) = the equilibrium's energy.

    The inner problem is its restriction; the grid contains that tip exactly.
    """
    for phi in (0.7, 2.6, -1.9):
        eq = equilibrium(robot, phi)
        tips = np.sort(np.append(np.radians(np.arange(-200.0, 201.0, 10.0)), eq.tip_rad))
        m = energy_map(robot, np.array([phi - 0.1, phi, phi + 0.1]), tips)
        i = int(np.flatnonzero(tips == eq.tip_rad)[0])
        assert m.total[i, 1] == pytest.approx(eq.energy, abs=tol.map_energy_abs)
        # and it is the lowest value of that column near the equilibrium (a minimum of E*)
        assert m.total[i, 1] <= m.total[i - 1, 1] and m.total[i, 1] <= m.total[i + 1, 1]


def test_minima_contain_the_stable_equilibria_of_the_response(coarse, robot: Robot) -> None:
    m = coarse
    min_phi, min_tip = m.minima()
    step = np.radians(TIP_STEP_DEG)
    checked = 0
    for phi_deg in (0.0, 90.0, 150.0, 180.0, 210.0, -120.0, -180.0, 330.0):
        phi = np.radians(phi_deg)
        at_phi = min_tip[np.isclose(min_phi, phi, atol=1e-12)]
        assert at_phi.size >= 1
        # stable equilibria at phi: on the branch from phi = 0 swept each way, after a full loop
        # (the other branch, where there is hysteresis), and relaxed from straight
        histories = [[0.0, phi_deg], [0.0, 250.0, phi_deg], [0.0, -250.0, phi_deg]]
        tips = [respond(robot, sweep_path(h, 0.5)).tip_rad[-1] for h in histories]
        if not np.isclose(np.cos(phi), -1.0):  # equilibrium() at phi = -180 deg: see test_solver
            tips.append(equilibrium(robot, phi).tip_rad)
        for tip in tips:
            # a tip angle and the same posture one turn later are both on the map's tip axis
            assert np.min(np.abs(at_phi - tip)) <= step, (
                phi_deg,
                np.degrees(tip),
                np.degrees(at_phi),
            )
            checked += 1
    assert checked == 30
    # with hysteresis the map has two minima at phi = 180 deg (the +- buckled postures)
    at_180 = min_tip[np.isclose(min_phi, np.pi, atol=1e-12)]
    assert np.any(at_180 > 1.5) and np.any(at_180 < -1.5)


def test_inner_problem_is_convex_for_the_default_robot(coarse, robot: Robot) -> None:
    assert robot.lam < convexity_limit(robot.n)
    assert coarse.inner_stable.all()
    for n in (2, 10, 37):
        kdd = 2 * np.eye(n - 1) - np.eye(n - 1, k=1) - np.eye(n - 1, k=-1)
        assert convexity_limit(n) == pytest.approx(n * n * np.linalg.eigvalsh(kdd)[0], rel=1e-12)
    assert convexity_limit(1) == np.inf
