"""Fits of simulated runs with known errors: recovery, intervals, files."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from amscr_ros.fit import FitOptions, fit_runs, rig_suggestion, write_rig_suggestion
from amscr_ros.fit.report import format_summary, result_json, write_robot_file
from amscr_ros.rig.coils import load_rig_config
from amscr_ros.rig.robot_config import load_robot


def _check_covered(result: Any, truth: Any, names: Any) -> list[str]:
    missed = []
    shown = truth.as_dict()
    for name in names:
        e = result.estimates[name]
        if not e.low <= shown[name] <= e.high:
            missed.append(f"{name}: {shown[name]:.5g} not in [{e.low:.5g}, {e.high:.5g}]")
    return missed


def test_recovers_the_known_errors_on_the_short_identification_sweep(
    linear_run: Any, linear_fit: Any, tol: Any
) -> None:
    result = linear_fit
    assert result.success, result.message
    assert _check_covered(result, linear_run.truth, result.free) == []
    lam = result.estimates["lambda"]
    assert abs(lam.value / linear_run.truth.lam - 1.0) < tol.lambda_rel
    # the configured robot is 3 % off: the fit must have moved, and the residuals shrunk
    assert abs(lam.initial / linear_run.truth.lam - 1.0) > 0.02
    assert result.rms_after_deg < 0.5 * result.rms_before_deg
    assert result.rms_after_deg < 2.0 * 0.3
    # every measured snap has its fitted one, within a few frames
    assert result.snaps and all(abs(s.fitted_dt_s) < 0.1 for s in result.snaps)
    assert result.estimates["magnetization_a_per_m"].value == pytest.approx(
        linear_run.true_robot.params.magnetization_a_per_m, rel=tol.lambda_rel
    )


def test_intervals_cover_the_truth_over_seeds(make_run: Any, tol: Any) -> None:
    """Six noise realizations (and psi spread of nothing else): the 95 % intervals hold."""
    seeds = range(6)
    covered: dict[str, int] = {}
    for seed in seeds:
        known = make_run("conventional", "short_sweep", seed=seed)
        result = fit_runs([known.data], known.configured, options=FitOptions(bootstrap=200))
        missed = {m.split(":")[0] for m in _check_covered(result, known.truth, result.free)}
        for name in result.free:
            covered[name] = covered.get(name, 0) + (name not in missed)
    assert all(c >= tol.coverage_min for c in covered.values()), covered


def test_the_linear_bootstrap_agrees_with_refitted_resamples(
    conventional_run: Any, tol: Any
) -> None:
    """One Gauss-Newton step per resample is what a full refit of it gives, here.

    The same 16 sign draws (same seed), solved both ways: their spreads agree.
    """
    linear = fit_runs(
        [conventional_run.data], conventional_run.configured, options=FitOptions(bootstrap=16)
    )
    refit = fit_runs(
        [conventional_run.data],
        conventional_run.configured,
        options=FitOptions(bootstrap=16, bootstrap_refits=16),
    )
    lo, hi = tol.bootstrap_ratio
    for name in linear.free:
        a = linear.estimates[name].bootstrap_se
        b = refit.estimates[name].bootstrap_se
        assert lo < b / a < hi, (name, a, b)


def test_two_runs_fitted_jointly_narrow_the_intervals(make_run: Any) -> None:
    a = make_run("conventional", "short_sweep", seed=0)
    b = make_run("conventional", "short_sweep", seed=1)
    one = fit_runs([a.data], a.configured, options=FitOptions(bootstrap=0))
    both = fit_runs([a.data, b.data], a.configured, options=FitOptions(bootstrap=0))
    assert both.success
    for name in one.free:
        ratio = both.estimates[name].se / one.estimates[name].se
        assert 0.5 < ratio < 0.9, (name, ratio)
    assert _check_covered(both, a.truth, both.free) == []


def test_a_gain_of_one_axis_is_recovered_with_lambda(make_run: Any) -> None:
    """gain_x free with gain_y the reference: the x axis 4 % stronger."""
    known = make_run(gain_error=(0.04, 0.0))
    result = fit_runs(
        [known.data],
        known.configured,
        options=FitOptions(
            free=(
                "lambda",
                "psi_tip_deg",
                "field_offset_deg",
                "camera_offset_deg",
                "delay_s",
                "gain_x",
            )
        ),
    )
    assert result.success, result.message
    assert _check_covered(result, known.truth, result.free) == []
    assert result.estimates["gain_x"].value == pytest.approx(1.04, abs=0.01)


def test_n_is_profiled_over_whole_numbers(make_run: Any) -> None:
    known = make_run("conventional", "short_sweep", n=7)
    free = ("lambda", "field_offset_deg", "camera_offset_deg", "delay_s", "n")
    result = fit_runs(
        [known.data],
        known.configured,
        options=FitOptions(free=free, n_range=(4, 14), bootstrap=0),
    )
    est = result.estimates["n"]
    assert est.low <= 7.0 <= est.high
    assert abs(est.value - 7.0) <= 1.0
    assert est.high - est.low <= 4.0
    assert {n for n, _ in result.n_profile} >= {4, 7, 14}


def test_a_fit_of_the_right_robot_changes_nothing_much(make_run: Any) -> None:
    """Fitting an error-free run starts at the truth and stays there."""
    known = make_run("conventional", "short_sweep", seed=2)
    truth_robot = known.true_robot
    result = fit_runs([known.data], truth_robot, options=FitOptions(bootstrap=0))
    assert result.estimates["lambda"].value == pytest.approx(truth_robot.lam, rel=2e-3)


def test_the_robot_file_is_read_back_by_load_robot(
    linear_run: Any, linear_fit: Any, tmp_path: Path
) -> None:
    result = linear_fit
    path = write_robot_file(result, tmp_path / "fitted.yaml", command="amscr fit x")
    robot = load_robot(path)
    assert robot.lam == pytest.approx(result.point.lam, rel=1e-9)
    assert robot.pattern.tip_rad == pytest.approx(result.point.psi_tip_rad, abs=1e-12)
    assert robot.n == result.point.n and robot.pattern.name == "linear"
    assert robot.params.free_length_m == linear_run.configured.params.free_length_m
    assert "amscr fit x" in path.read_text()


def test_the_rig_suggestion_is_a_rig_file_with_the_true_coil_constants(
    linear_fit: Any, tmp_path: Path
) -> None:
    result = linear_fit
    rig = load_rig_config(None)
    data = rig_suggestion(result, rig)
    assert data is not None
    path = write_rig_suggestion(result, rig, tmp_path / "rig.yaml")
    assert path is not None
    loaded = load_rig_config(path)
    k = np.asarray(loaded.calibration.matrix)
    angle = math.atan2(k[1, 0], k[0, 0])
    assert math.degrees(angle) == pytest.approx(result.estimates["field_offset_deg"].value)
    assert loaded.current_limit_a == rig.current_limit_a


def test_no_rig_suggestion_without_rig_parameters(conventional_run: Any) -> None:
    result = fit_runs(
        [conventional_run.data],
        conventional_run.configured,
        options=FitOptions(free=("lambda", "camera_offset_deg"), bootstrap=0),
    )
    assert rig_suggestion(result, load_rig_config(None)) is None


def test_summary_and_json_name_what_was_fitted(conventional_run: Any) -> None:
    result = fit_runs([conventional_run.data], conventional_run.configured)
    text = format_summary(result)
    for word in ("lambda", "field_offset_deg", "correlations", "residual RMS", "snaps"):
        assert word in text
    out = result_json(result, robot_file=None, rig_file=None)
    for key in ("parameters", "rms_before_deg", "rms_after_deg", "robot_file"):
        assert key in out
    assert set(out["parameters"]["lambda"]) >= {"value", "low", "high"}
    assert "psi_tip_deg" not in out["parameters"]  # the uniform robot has none


def test_the_fit_pulls_on_a_fixed_delay(make_run: Any) -> None:
    """A delay the fit holds at 0 while the run has one is named in the notes."""
    known = make_run("conventional", "short_sweep", relaxation_s=0.02)
    result = fit_runs(
        [known.data],
        known.configured,
        options=FitOptions(free=("lambda", "field_offset_deg", "camera_offset_deg"), bootstrap=0),
    )
    assert any("delay_s" in n and "pull" in n for n in result.notes), result.notes


def test_a_field_offset_known_from_elsewhere_can_be_held(linear_run: Any) -> None:
    """A field offset held at its value narrows psi_tip's interval.

    psi_tip and the field offset are nearly one direction for a linear pattern.
    """
    free = ("lambda", "psi_tip_deg", "camera_offset_deg", "delay_s")
    held = fit_runs(
        [linear_run.data],
        linear_run.configured,
        options=FitOptions(free=free, fixed=(("field_offset_deg", 1.5),), bootstrap=0),
    )
    both = fit_runs([linear_run.data], linear_run.configured, options=FitOptions(bootstrap=0))
    assert held.point.field_offset_rad == pytest.approx(math.radians(1.5))
    assert held.estimates["psi_tip_deg"].se < 0.5 * both.estimates["psi_tip_deg"].se
    assert _check_covered(held, linear_run.truth, free) == []
    assert any("held at 1.5" in n for n in held.notes)
