"""Replay of runs that went wrong: a dead predictor or tracker, a lagging series, the ramp.

Stale stretches are marked and left out (issue 8 item 3); postures are read where the
series agree on the field and the ramp-up of |H| is not a snap (issue 10 item 5).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from amscr_ros.bags import BagInputError, BagWriter, compare, compare_with_robot, load_run
from amscr_ros.bags import topics as T
from amscr_ros.bags import types as M
from amscr_ros.bags.replay import ROW_MEASUREMENT, ROW_PREDICTION, ROW_TRUTH, format_table
from amscr_ros.cli import main

STEP_NS = 100_000_000
T0 = 1_700_000_000_000_000_000


def write_run(
    path: Path,
    magnitude: np.ndarray,
    direction_deg: np.ndarray,
    tip_deg: np.ndarray,
    *,
    pred_until: int | None = None,
    meas_until: int | None = None,
    truth_lag: int = 0,
    prefix: str = "",
) -> Path:
    """One message of each series per step (as conftest's synthetic run), with faults.

    ``pred_until`` / ``meas_until``: the predictor / tracker dies at that step;
    ``truth_lag``: the true posture answers the field of that many steps before.
    """
    names = {spec.name: f"{prefix}/{spec.name}" for spec in T.DEFAULT_TOPICS}
    with BagWriter(
        path, topics=[(names[s.name], s.msgtype, s.qos) for s in T.DEFAULT_TOPICS]
    ) as bag:
        for k, (mag, phi_deg, tip) in enumerate(
            zip(magnitude, direction_deg, tip_deg, strict=True)
        ):
            t = T0 + k * STEP_NS
            phi = math.radians(phi_deg)
            bag.write(names[T.FIELD_APPLIED], t, M.make_field_state(t, mag, phi))
            j = max(k - truth_lag, 0)
            lagged = {
                "field_magnitude": magnitude[j],
                "field_direction": math.radians(direction_deg[j]),
            }
            bag.write(
                names[T.TRUE_POSTURE],
                t + 2_000_000,
                M.make_posture(t + 2_000_000, [math.radians(tip_deg[j])], **lagged),
            )
            if pred_until is None or k < pred_until:
                bag.write(
                    names[T.PREDICTED_POSTURE],
                    t + 3_000_000,
                    M.make_posture(
                        t + 3_000_000,
                        [math.radians(tip - 0.5)],
                        field_magnitude=mag,
                        field_direction=phi,
                    ),
                )
            if meas_until is None or k < meas_until:
                bag.write(
                    names[T.TRACKER_TIP],
                    t + 20_000_000,
                    M.make_tip_measurement(t + 20_000_000, math.radians(tip_deg[j] + 1.0)),
                )
    return path


def test_a_dead_predictor_is_marked_stale_and_left_out(
    tmp_path: Path, toy: SimpleNamespace
) -> None:
    magnitude, direction = toy.sweep_deg()
    tip = toy.tip_deg(direction)
    dies = int(0.28 * magnitude.size)
    run = load_run(write_run(tmp_path / "dead", magnitude, direction, tip, pred_until=dies))
    c = compare(run)
    report = c.stale[ROW_PREDICTION]
    # stale once its last message (at step dies - 1, +3 ms) is older than
    # max(1 s, 10 x 0.1 s) at a sample (+20 ms): from step dies + 9 on
    assert report.samples == run.n - dies - 9
    assert 0.6 < report.fraction < 0.75 and len(report.stretches) == 1
    assert report.stretches[0].held_from_s == pytest.approx((dies - 1) * 0.1 - 0.017, abs=1e-6)
    # the errors use the fresh samples only: about the 1.5 deg offset of the synthetic
    # run (the 9 samples held before the prediction counts as stale add a little), where
    # holding the last prediction to the end gives tens of degrees
    held = compare(run, stale_after_s=1e9).sweep["prediction - measurement"].rms_deg
    assert c.sweep["prediction - measurement"].rms_deg < 2.0 < 20.0 < held
    assert c.sweep["prediction - measurement"].n < run.n - report.samples
    assert c.stale_mask[ROW_PREDICTION].sum() == report.samples
    # postures that fall in the stale stretch say so; the others keep their values
    for k, flag, value in zip(
        c.posture_index, c.table_stale[ROW_PREDICTION], c.table_deg[ROW_PREDICTION], strict=True
    ):
        assert flag == bool(c.stale_mask[ROW_PREDICTION][k])
        assert np.isnan(value) == flag
    assert any(c.table_stale[ROW_PREDICTION])
    text = format_table(c)
    assert "stale" in text and "model prediction: " in text and "left out" in text
    assert ROW_MEASUREMENT not in c.stale and ROW_TRUTH not in c.stale


def test_a_dead_tracker_leaves_a_gap_that_is_reported(
    tmp_path: Path, toy: SimpleNamespace
) -> None:
    magnitude, direction = toy.sweep_deg()
    tip = toy.tip_deg(direction)
    dies = magnitude.size // 2
    run = load_run(write_run(tmp_path / "blind", magnitude, direction, tip, meas_until=dies))
    assert run.n == dies  # the samples are the measurements
    c = compare(run)
    gap = c.stale[ROW_MEASUREMENT]
    assert gap.samples == 0 and len(gap.stretches) == 1
    assert gap.stretches[0].end_s - gap.stretches[0].start_s == pytest.approx(
        (magnitude.size - dies) * 0.1 - 0.02 + 0.0, abs=0.05
    )
    assert "no valid" in format_table(c)


def test_the_json_and_the_plot_say_what_was_stale(
    tmp_path: Path, toy: SimpleNamespace, capsys: pytest.CaptureFixture[str]
) -> None:
    magnitude, direction = toy.sweep_deg()
    bag = write_run(
        tmp_path / "dead", magnitude, direction, toy.tip_deg(direction), pred_until=100
    )
    assert main(["replay", str(bag), "--out", str(tmp_path / "out"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    stale = out["stale"][ROW_PREDICTION]
    assert stale["samples"] > 0 and stale["stretches"][0]["samples"] == stale["samples"]
    assert out["table_stale"][ROW_PREDICTION].count(True) >= 1
    assert any("stale" in note for note in out["notes"])
    assert (tmp_path / "out" / "replay_hysteresis.png").stat().st_size > 10_000


def dwell_then_turn() -> tuple[np.ndarray, np.ndarray]:
    """|H| ramps in 5 steps at phi = 0, holds 5 steps, then phi turns 7.5 deg a step to 90.

    (The toy robot does not snap below 150 deg.)
    """
    ramp = np.linspace(6e3, 30e3, 5)
    magnitude = np.concatenate([ramp, np.full(5 + 12, 30e3)])
    direction = np.concatenate([np.zeros(10), 7.5 * np.arange(1, 13)])
    return magnitude, direction


def test_theta_3_is_read_where_the_series_agree_on_the_field(
    tmp_path: Path, toy: SimpleNamespace
) -> None:
    """The truth (and the frames of it) lag the field by a step.

    At phi = 7.5 a prediction of the turned field would meet a robot that has not turned.
    """
    magnitude, direction = dwell_then_turn()
    tip = toy.tip_deg(direction)
    run = load_run(write_run(tmp_path / "lag", magnitude, direction, tip, truth_lag=1))
    c = compare(run)
    assert c.posture_index[2] == 9  # the end of the dwell, not the first sample of the turn
    assert c.posture_phi_deg[2] == 0.0 and c.posture_field_spread_deg[2] == 0.0
    assert c.table_deg[ROW_TRUTH][2] == 0.0 and c.table_deg[ROW_PREDICTION][2] == -0.5
    # every turning sample has the truth one step (7.5 deg) behind, and the table says so
    assert c.posture_field_spread_deg[3] == pytest.approx(7.5, abs=1e-9)
    assert any("theta_4" in note and "7.5 deg apart" in note for note in c.notes)


def test_the_ramp_of_the_field_is_not_a_snap(tmp_path: Path, toy: SimpleNamespace) -> None:
    """A linear-pattern robot bends as |H| comes up at phi = 0: 0 -> -27 deg in one frame."""
    magnitude, direction = dwell_then_turn()
    tip = toy.tip_deg(direction) - 27.3 * (magnitude >= 18e3)
    run = load_run(write_run(tmp_path / "ramp", magnitude, direction, tip))
    c = compare(run)
    assert c.snaps == () and len(c.jumps) == 1
    assert math.degrees(c.jumps[0].jump_rad) == pytest.approx(-27.3, abs=1e-9)
    assert any("not counted as a snap" in note for note in c.notes)
    # a real snap at full field still is one
    snapped = tip + 200.0 * (np.arange(tip.size) >= 18)
    c2 = compare(load_run(write_run(tmp_path / "snap", magnitude, direction, snapped)))
    assert len(c2.snaps) == 1 and c2.snaps[0].index == 18


def test_a_slow_trackers_steps_are_no_snaps_but_its_snaps_are(
    tmp_path: Path, toy: SimpleNamespace
) -> None:
    """A gap in the samples: the tip moves 36 deg over 45 deg of phi, continuously."""
    from amscr_ros.bags.replay import detect_snaps

    magnitude, direction = dwell_then_turn()
    tip = toy.tip_deg(direction)
    run = load_run(write_run(tmp_path / "gappy", magnitude, direction, tip))
    keep = np.ones(run.n, dtype=bool)
    keep[13:18] = False  # five frames missing: phi moves 45 deg, the tip 36 deg
    measured = np.where(keep, run.measured, np.nan)
    options = {"threshold_rad": math.radians(20)}
    assert len(detect_snaps(run.t_ns, run.field_direction, measured, **options)) == 1
    assert detect_snaps(run.t_ns, run.field_direction, measured, max_slope=3.0, **options) == ()
    # a branch change of 200 deg across the same gap is a snap all the same
    snapped = np.where(np.arange(run.n) >= 18, measured + math.radians(200.0), measured)
    (snap,) = detect_snaps(run.t_ns, run.field_direction, snapped, max_slope=3.0, **options)
    assert snap.index == 18


def test_namespaced_topics(tmp_path: Path, toy: SimpleNamespace) -> None:
    magnitude, direction = dwell_then_turn()
    tip = toy.tip_deg(direction)
    run = load_run(write_run(tmp_path / "rig1", magnitude, direction, tip, prefix="/rig1"))
    assert run.n == magnitude.size and run.topics[T.TRACKER_TIP] == "/rig1/tracker/tip"
    assert run.sample_source == T.TRACKER_TIP


def test_compare_with_robot_and_replay_robot_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The fit helper's entry: a Run and a robot in, the comparison out."""
    from amscr_ros.config_paths import config_path
    from amscr_ros.rig.robot_config import load_robot

    shipped = Path(__file__).resolve().parents[2] / "bags" / "reference_short_sweep_conventional"
    run = load_run(shipped)
    recorded = compare(run)
    robot_file = config_path("robots", "conventional.yaml")
    c = compare_with_robot(run, load_robot(robot_file))
    assert c.prediction_source == "recomputed" and c.robot == load_robot(robot_file).name
    assert (
        c.sweep["prediction - truth"].rms_deg < recorded.sweep["prediction - truth"].rms_deg + 1.0
    )
    with pytest.raises(BagInputError, match="do not pass predict"):
        compare_with_robot(run, load_robot(robot_file), predict=lambda m, d: m)
    assert (
        main(
            ["replay", str(shipped), "--robot", str(robot_file), "--out", str(tmp_path), "--json"]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["prediction_source"] == "recomputed" and out["robot"] == c.robot
    assert out["table_deg"][ROW_PREDICTION] == pytest.approx(
        np.asarray(c.table_deg[ROW_PREDICTION]).tolist(), abs=1e-9
    )
