"""The forward model: the field model, and exact derivatives against finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amscr_ros.fit.forward import COLUMN, field_model, predict, robot_at, wrap_angle
from amscr_ros.fit.parameters import CONTINUOUS, FitPoint, initial_point
from amscr_ros.model import respond, sweep_path
from amscr_ros.rig.robot_config import load_robot

STEPS = {  # finite-difference steps, internal units
    "lambda": 1e-5,
    "psi_tip_deg": 1e-6,
    "field_offset_deg": 1e-6,
    "camera_offset_deg": 1e-6,
    "gain_x": 1e-6,
    "gain_y": 1e-6,
    "delay_s": 1e-6,
}


def _history() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A sweep 0 -> 300 -> -300 deg at 40 kA/m, 60 deg/s, 30 samples/s, and its rates."""
    phi = sweep_path([0.0, 300.0, -300.0], 2.0)
    t = np.arange(phi.size) / 30.0
    mag = np.full(phi.size, 40e3)
    dphi = np.gradient(phi, t)
    return t, phi, mag, dphi, np.zeros(phi.size)


def test_field_model_is_the_identity_without_errors_and_a_rotation_with_an_offset() -> None:
    phi = np.radians(np.linspace(-400.0, 400.0, 81))
    mag = np.full(phi.size, 30e3)
    plain = field_model(phi, mag, FitPoint(lam=1.0))
    np.testing.assert_allclose(plain.phi, phi, atol=1e-12)
    np.testing.assert_allclose(plain.magnitude, mag)
    turned = field_model(phi, mag, FitPoint(lam=1.0, field_offset_rad=0.1))
    np.testing.assert_allclose(turned.phi, phi + 0.1, atol=1e-12)


def test_field_model_gains_scale_the_axes() -> None:
    """Phi = 0 is the +y axis (gain_y), phi = 90 deg is -x (gain_x)."""
    phi = np.radians([0.0, 90.0, 180.0, -90.0, 45.0])
    mag = np.full(phi.size, 1000.0)
    fld = field_model(phi, mag, FitPoint(lam=1.0, gain_x=1.1, gain_y=0.9))
    np.testing.assert_allclose(fld.magnitude[:4], [900.0, 1100.0, 900.0, 1100.0])
    # at 45 deg the direction turns toward the stronger axis (x: larger |phi|)
    assert fld.phi[4] > phi[4]
    np.testing.assert_allclose(fld.phi[:4], phi[:4], atol=1e-12)


def test_field_model_derivatives_match_finite_differences() -> None:
    t, phi, mag, dphi, dmag = _history()
    base = FitPoint(lam=1.0, field_offset_rad=0.02, gain_x=1.03, gain_y=0.98, delay_s=0.01)
    fld = field_model(phi, mag, base, dphi_rec_dt=dphi, dmag_rec_dt=dmag)
    for name in ("field_offset_deg", "gain_x", "gain_y"):
        h = STEPS[name]
        moved = field_model(phi, mag, base.with_values({name: base.value(name) + h}))
        k = COLUMN[name]
        np.testing.assert_allclose((moved.phi - fld.phi) / h, fld.dphi[:, k], rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(
            (moved.magnitude - fld.magnitude) / h, fld.dmag[:, k], rtol=1e-4, atol=1e-3
        )


@pytest.mark.parametrize("robot_name", ["conventional", "linear_optimal"])
def test_prediction_follows_the_model_response(robot_name: str) -> None:
    """Without rig errors the forward model is model.respond along the same history."""
    robot = load_robot(robot_name)
    t, phi, mag, _, _ = _history()
    pred = predict(robot, t, phi, mag, initial_point(robot), jacobian=False)
    ref = respond(robot, phi, mag)
    np.testing.assert_allclose(pred.tip, ref.tip_rad, atol=1e-8)
    assert len(pred.snaps) == len(ref.snaps) >= 2


def test_camera_offset_adds_to_every_angle() -> None:
    robot = load_robot("conventional")
    t, phi, mag, _, _ = _history()
    a = predict(robot, t, phi, mag, initial_point(robot), jacobian=False)
    b = predict(robot, t, phi, mag, FitPoint(lam=robot.lam, camera_offset_rad=0.05, n=10))
    np.testing.assert_allclose(b.tip - a.tip, 0.05, atol=1e-12)


def test_robot_at_keeps_the_pattern_shape() -> None:
    robot = load_robot("linear_optimal")
    moved = robot_at(robot, FitPoint(lam=3.0, psi_tip_rad=1.0, n=14))
    assert moved.pattern.name == "linear" and moved.n == 14
    assert math.isclose(moved.lam, 3.0) and math.isclose(moved.pattern.tip_rad, 1.0)
    assert moved.params.width_m == robot.params.width_m


@pytest.mark.parametrize("robot_name", ["conventional", "linear_optimal"])
def test_tip_derivatives_match_finite_differences(robot_name: str, tol: object) -> None:
    """D tip / d p from the implicit function theorem, for every continuous parameter."""
    robot = load_robot(robot_name)
    t, phi, mag, dphi, dmag = _history()
    base = FitPoint(
        lam=robot.lam,
        psi_tip_rad=robot.pattern.tip_rad,
        field_offset_rad=0.02,
        gain_x=1.02,
        gain_y=0.99,
        delay_s=0.004,
        n=robot.n,
    )

    def run(point: FitPoint, jacobian: bool) -> object:
        shifted = phi - point.delay_s * dphi  # the field at t - delay (linear history)
        return predict(
            robot,
            t,
            shifted,
            mag,
            point,
            dphi_rec_dt=dphi,
            dmag_rec_dt=dmag,
            jacobian=jacobian,
        )

    ref = run(base, True)
    assert ref.jac is not None
    for name in CONTINUOUS:
        if name == "psi_tip_deg" and robot.pattern.name == "uniform":
            continue
        h = STEPS[name]
        moved = run(base.with_values({name: base.value(name) + h}), False)
        same = moved.branch == ref.branch
        # away from the folds (where the derivative is unbounded)
        margin = np.ones(t.size, dtype=bool)
        for sn in ref.snaps:
            margin[max(sn.index - 3, 0) : sn.index + 4] = False
        ok = same & margin
        fd = (moved.tip - ref.tip) / h
        np.testing.assert_allclose(
            fd[ok],
            ref.jac[ok, COLUMN[name]],
            rtol=tol.derivative_rel,  # type: ignore[attr-defined]
            atol=tol.derivative_abs,  # type: ignore[attr-defined]
            err_msg=name,
        )


@pytest.mark.parametrize("robot_name", ["conventional", "linear_optimal"])
def test_fold_time_derivatives_match_finite_differences(robot_name: str) -> None:
    robot = load_robot(robot_name)
    t, phi, mag, _, _ = _history()
    base = FitPoint(
        lam=robot.lam,
        psi_tip_rad=robot.pattern.tip_rad,
        gain_x=1.01,
        gain_y=0.99,
        n=robot.n,
    )
    ref = predict(robot, t, phi, mag, base)
    assert ref.snaps
    for name in ("lambda", "psi_tip_deg", "field_offset_deg", "gain_x", "gain_y"):
        if name == "psi_tip_deg" and robot.pattern.name == "uniform":
            continue
        h = STEPS[name] * 10
        moved = predict(robot, t, phi, mag, base.with_values({name: base.value(name) + h}))
        assert len(moved.snaps) == len(ref.snaps)
        for a, b in zip(ref.snaps, moved.snaps, strict=True):
            fd = (b.t_s - a.t_s) / h
            assert fd == pytest.approx(a.dt_dp[COLUMN[name]], rel=1e-3, abs=1e-6), name


def test_wrap_angle() -> None:
    np.testing.assert_allclose(
        wrap_angle(np.array([0.0, 3 * np.pi, -3 * np.pi + 0.1])), [0.0, np.pi, -np.pi + 0.1]
    )
