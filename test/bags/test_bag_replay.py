"""load_run / compare / format_table / plot_hysteresis on the synthetic run of conftest.py."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from amscr_ros.bags import topics as T
from amscr_ros.bags.replay import (
    PAIRS,
    ROW_MEASUREMENT,
    ROW_PREDICTION,
    ROW_TRUTH,
    compare,
    detect_snaps,
    format_table,
    load_run,
    plot_hysteresis,
    zoh,
)

TRUTH = [-120.0, -72.0, 0.0, 72.0, 120.0]
PHI = [-150.0, -90.0, 0.0, 90.0, 150.0]


def test_zoh_kernel() -> None:
    src_t = np.array([10, 20, 20, 40])
    values = np.array([1.0, 2.0, 3.0, 4.0])
    out = zoh(src_t, values, np.array([5, 10, 19, 20, 39, 40, 100]))
    assert np.array_equal(out, [np.nan, 1.0, 1.0, 3.0, 3.0, 4.0, 4.0], equal_nan=True)
    shuffled = zoh(src_t[::-1], values[::-1], np.array([25]))
    assert shuffled[0] in (2.0, 3.0)
    assert np.isnan(zoh(np.array([]), np.array([]), np.array([1, 2]))).all()


def test_detect_snaps_kernel() -> None:
    tip = np.radians([0.0, 1.0, np.nan, 2.0, 40.0, 41.0])
    phi = np.radians([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    (snap,) = detect_snaps(np.arange(6), phi, tip, threshold_rad=math.radians(20))
    assert snap.index == 4 and math.isclose(math.degrees(snap.jump_rad), 38.0)
    assert math.isclose(math.degrees(snap.phi_before_rad), 3.0)
    with pytest.raises(ValueError, match="snap threshold"):
        detect_snaps(np.arange(6), phi, tip, threshold_rad=0.0)


def test_load_run_aligns_on_valid_measurements(
    synthetic_run_bag: Path, toy: SimpleNamespace
) -> None:
    run = load_run(synthetic_run_bag)
    magnitude, direction = toy.sweep_deg()
    assert run.sample_source == T.TRACKER_TIP and run.field_source == "/" + T.FIELD_APPLIED
    assert run.n == magnitude.size  # one valid measurement per step; invalid ones dropped
    assert run.invalid_measurements == len(range(3, magnitude.size, 7))
    assert np.array_equal(run.t_ns, toy.t0_ns + np.arange(run.n) * toy.step_ns + 20_000_000)
    assert np.allclose(np.degrees(run.field_direction), direction)
    assert np.allclose(run.field_magnitude, magnitude)
    truth = toy.tip_deg(direction)
    assert np.allclose(np.degrees(run.true), truth)
    assert np.allclose(np.degrees(run.measured), truth + toy.meas_offset_deg)
    assert np.allclose(np.degrees(run.predicted), truth + toy.pred_offset_deg)
    assert [e.kind_name for e in run.events] == ["start", "end"]
    assert run.has_measurement and run.has_truth and run.has_prediction
    with pytest.raises(ValueError):
        run.measured[0] = 0.0  # read-only arrays
    log = load_run(synthetic_run_bag, clock="log")
    assert np.allclose(log.measured, run.measured, equal_nan=True)


def test_table_with_recorded_predictions(synthetic_run_bag: Path, tol: Any) -> None:
    c = compare(load_run(synthetic_run_bag))
    assert list(c.table_deg) == [ROW_PREDICTION, ROW_TRUTH, ROW_MEASUREMENT]
    assert c.prediction_source == "recorded" and c.extreme_reference == "measurement"
    assert np.allclose(c.posture_phi_deg, PHI, atol=tol.angle_deg)
    assert np.allclose(c.table_deg[ROW_TRUTH], TRUTH, atol=tol.angle_deg)
    assert np.allclose(c.table_deg[ROW_MEASUREMENT], np.add(TRUTH, 1.0), atol=tol.angle_deg)
    assert np.allclose(c.table_deg[ROW_PREDICTION], np.add(TRUTH, -0.5), atol=tol.angle_deg)
    assert np.allclose(c.errors_deg["prediction - measurement"], -1.5, atol=tol.angle_deg)
    assert np.allclose(c.errors_deg["prediction - truth"], -0.5, atol=tol.angle_deg)
    assert np.allclose(c.errors_deg["measurement - truth"], 1.0, atol=tol.angle_deg)
    expected = {
        "prediction - measurement": 1.5,
        "prediction - truth": 0.5,
        "measurement - truth": 1.0,
    }
    for name, _, _ in PAIRS:
        assert math.isclose(c.sweep[name].rms_deg, expected[name], abs_tol=tol.rms_deg)
        assert math.isclose(c.sweep[name].max_deg, expected[name], abs_tol=tol.rms_deg)
        assert c.sweep_all[name].n == c.n_samples
        assert c.sweep[name].n == c.n_samples - c.transition_samples
    # theta_3 is the first sample at full field, after the 10 ramp steps
    assert c.posture_index[2] == 10
    snaps = [
        (
            round(math.degrees(s.phi_before_rad)),
            round(math.degrees(s.phi_after_rad)),
            round(math.degrees(s.jump_rad), 6),
        )
        for s in c.snaps
    ]
    assert snaps == [
        (150, 151, -189.2),
        (100, 99, 189.2),
        (-150, -151, 189.2),
        (-100, -99, -189.2),
    ]


def test_recomputed_predictions(synthetic_run_bag: Path, toy: SimpleNamespace, tol: Any) -> None:
    run = load_run(synthetic_run_bag)
    calls = []

    def predict(magnitude: np.ndarray, direction: np.ndarray) -> np.ndarray:
        calls.append(magnitude.size)
        return toy.predict(magnitude, direction)

    for predict_on in ("field", "samples"):
        c = compare(run, predict=predict, predict_on=predict_on)
        assert c.prediction_source == "recomputed"
        assert np.allclose(c.table_deg[ROW_PREDICTION], TRUTH, atol=tol.angle_deg)
        assert math.isclose(c.sweep["prediction - truth"].rms_deg, 0.0, abs_tol=tol.rms_deg)
        assert math.isclose(c.sweep["prediction - measurement"].rms_deg, 1.0, abs_tol=tol.rms_deg)
    assert calls == [run.field_t_ns.size, run.n]
    with pytest.raises(ValueError, match="predict returned shape"):
        compare(run, predict=lambda m, d: np.zeros(3))


def test_real_rig_has_no_truth_row(synthetic_run_bag_no_truth: Path, tol: Any) -> None:
    c = compare(load_run(synthetic_run_bag_no_truth))
    assert list(c.table_deg) == [ROW_PREDICTION, ROW_MEASUREMENT]
    assert list(c.sweep) == ["prediction - measurement"]
    assert np.allclose(c.table_deg[ROW_MEASUREMENT], np.add(TRUTH, 1.0), atol=tol.angle_deg)


def test_format_table(synthetic_run_bag: Path) -> None:
    text = format_table(compare(load_run(synthetic_run_bag)))
    lines = text.splitlines()
    assert lines[0].split()[-5:] == ["theta_1", "theta_2", "theta_3", "theta_4", "theta_5"]
    row = {line[:32].strip(): line[32:].split() for line in lines[:8]}
    assert row["measurement (tracker)"] == ["-119.0", "-71.0", "1.0", "73.0", "121.0"]
    assert row["model prediction"] == ["-120.5", "-72.5", "-0.5", "71.5", "119.5"]
    assert row["simulated truth"] == ["-120.0", "-72.0", "0.0", "72.0", "120.0"]
    assert row["field direction phi (deg)"] == ["-150.0", "-90.0", "0.0", "90.0", "150.0"]
    widths = {len(line) for line in lines[:3] + lines[3:6]}
    assert len(widths) == 1  # fixed width
    assert "RMS    1.5 deg" in text and "snaps (jumps > 20.0 deg): 4" in text


def test_plot_is_written(synthetic_run_bag: Path, tmp_path: Path) -> None:
    run = load_run(synthetic_run_bag)
    out = plot_hysteresis(run, compare(run), tmp_path / "loop.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000


def test_bag_without_any_series(tmp_path: Path) -> None:
    from amscr_ros.bags.errors import BagReadError
    from amscr_ros.bags.writer import BagWriter

    BagWriter(tmp_path / "empty", topics=T.DEFAULT_TOPICS).finish()
    with pytest.raises(BagReadError, match="no tip measurement, posture or field"):
        load_run(tmp_path / "empty")


def test_samples_next_to_a_snap_are_left_out_of_the_sweep_error(synthetic_run_bag: Path) -> None:
    """A prediction that snaps one sample late differs by ~200 deg there: timing, not the model."""
    run = load_run(synthetic_run_bag)
    base = compare(run)
    assert base.snaps, "the synthetic run has snaps"
    late = np.array(run.measured)
    k = base.snaps[0].index
    late[k] = late[k - 1]  # the measurement changes branch one sample later

    def predict(m: np.ndarray, d: np.ndarray) -> np.ndarray:
        return late

    c = compare(run, predict=predict, predict_on="samples", transition_window_s=0.0)
    wide = compare(run, predict=predict, predict_on="samples", transition_window_s=1e6)
    assert c.sweep_all["prediction - measurement"].max_deg > 50.0
    assert wide.sweep["prediction - measurement"].n == 0
    assert c.transition_samples < wide.transition_samples
    with pytest.raises(ValueError, match="transition_window_s"):
        compare(run, transition_window_s=-1.0)
