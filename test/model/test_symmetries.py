"""The exact equivalences of model.md: negating psi mirrors, offsetting psi shifts phi."""

from __future__ import annotations

import numpy as np
import pytest

from amscr_ros.model import Pattern, Robot, respond, sweep_path, workspace

SEEDS = [0, 1, 5, 6]  # random custom patterns whose sweeps snap (checked in the tests)


def _random_robot(seed: int) -> Robot:
    rng = np.random.default_rng(seed)
    samples = rng.uniform(-2.5, 2.5, size=int(rng.integers(2, 9)))
    return Robot(
        pattern=Pattern.custom(samples),
        n=int(rng.integers(4, 16)),
        discretization=("paper", "trapezoid")[seed % 2],
    )


def _sweep(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed + 100)
    turns = rng.uniform(-400, 400, size=3)
    return sweep_path(np.concatenate([[rng.uniform(-30, 30)], turns]), 0.5)


def test_pattern_transforms_are_exact() -> None:
    rng = np.random.default_rng(9)
    s = rng.uniform(0, 1, 50)
    for p in (Pattern.custom(rng.uniform(-2, 2, 5)), Pattern("exponential", 1.2), Pattern()):
        np.testing.assert_array_equal(p.negated()(s), -p(s))
        c = rng.uniform(-4, 4)
        np.testing.assert_allclose(p.offset(c)(s), p(s) + c, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(p.negated().negated()(s), p(s))


@pytest.mark.parametrize("seed", SEEDS)
def test_negated_pattern_mirrors_the_response(seed: int, tol) -> None:
    robot = _random_robot(seed)
    mirror = robot.with_(pattern=robot.pattern.negated())
    phis = _sweep(seed)
    a = respond(robot, phis)
    b = respond(mirror, -phis)
    assert a.stable.all() and b.stable.all()
    assert a.snaps, "the sweep must pass folds"
    np.testing.assert_allclose(b.theta, -a.theta, rtol=0, atol=tol.round_off)
    assert len(a.snaps) == len(b.snaps)
    for sa, sb in zip(a.snaps, b.snaps, strict=True):
        assert sb.phi_rad == pytest.approx(-sa.phi_rad, abs=tol.fold_phi, nan_ok=True)
        assert sb.tip_after_rad == pytest.approx(-sa.tip_after_rad, abs=tol.round_off)


@pytest.mark.parametrize("seed", SEEDS)
def test_offset_pattern_shifts_the_response_in_field_direction(seed: int, tol) -> None:
    robot = _random_robot(seed)
    c = float(np.random.default_rng(seed + 7).uniform(-3, 3))
    shifted = robot.with_(pattern=robot.pattern.offset(c))
    phis = _sweep(seed)
    a = respond(robot, phis)
    b = respond(shifted, phis + c)
    np.testing.assert_allclose(b.theta, a.theta, rtol=0, atol=tol.round_off)
    assert len(a.snaps) == len(b.snaps)
    for sa, sb in zip(a.snaps, b.snaps, strict=True):
        assert sb.phi_rad == pytest.approx(sa.phi_rad + c, abs=tol.fold_phi, nan_ok=True)


@pytest.mark.parametrize("seed", SEEDS)
def test_workspace_of_the_negated_pattern_is_mirrored(seed: int, tol) -> None:
    robot = _random_robot(seed)
    a = workspace(robot)
    b = workspace(robot.with_(pattern=robot.pattern.negated()))
    assert np.isfinite(a.snap_plus_phi) and np.isfinite(a.snap_minus_phi)
    assert b.max_plus == pytest.approx(-a.max_minus, abs=tol.round_off)
    assert b.max_minus == pytest.approx(-a.max_plus, abs=tol.round_off)
    assert b.snap_plus_phi == pytest.approx(-a.snap_minus_phi, abs=tol.fold_phi, nan_ok=True)
    assert b.snap_minus_phi == pytest.approx(-a.snap_plus_phi, abs=tol.fold_phi, nan_ok=True)
    assert b.tip_at_zero == pytest.approx(-a.tip_at_zero, abs=tol.round_off)
    assert b.usable == pytest.approx(a.usable, abs=tol.round_off)
