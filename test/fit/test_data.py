"""Reading a run for a fit: samples, transients, measured snaps, blocks, bad input."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from amscr_ros.bags import topics as T
from amscr_ros.fit import FitInputError, prepare_run
from amscr_ros.fit.data import block_index, detect_measured_snaps


def _fake_run(
    t_s: np.ndarray,
    tip: np.ndarray,
    field_t_s: np.ndarray,
    phi: np.ndarray,
    mag: np.ndarray,
    **extra: Any,
) -> Any:
    t_ns = (np.asarray(t_s) * 1e9).astype(np.int64) + 10**9
    defaults = dict(
        path=Path("fake_bag"),
        t_ns=t_ns,
        measured=np.asarray(tip, dtype=float),
        sample_source=T.TRACKER_TIP,
        has_measurement=bool(np.isfinite(tip).any()),
        invalid_measurements=0,
        field_t_ns=(np.asarray(field_t_s) * 1e9).astype(np.int64) + 10**9,
        field_direction_all=np.asarray(phi, dtype=float),
        field_magnitude_all=np.asarray(mag, dtype=float),
        field_source="/field/applied",
        has_prediction=False,
        predicted=np.full(t_ns.size, np.nan),
    )
    defaults.update(extra)
    return SimpleNamespace(**defaults)


def test_a_field_switched_on_at_once_is_transient_and_its_jump_no_snap() -> None:
    """The linear robot jumps to -27 deg when the field comes on: not a snap."""
    t = np.arange(40) / 30.0
    tip = np.where(t < 0.5, 0.0, math.radians(-27.0))
    mag = np.where(t < 0.5, 0.0, 30e3)
    data = prepare_run(_fake_run(t, tip, t, np.zeros(t.size), mag), metadata={})
    assert data.transient[np.argmax(t >= 0.5)]
    assert data.snaps == ()


def test_a_jump_at_a_steady_field_is_a_snap_with_its_frame_gap() -> None:
    t = np.arange(60) / 30.0
    phi = np.radians(100.0 * t)
    tip = np.where(t < 1.0, 0.8 * phi, 0.8 * phi - math.radians(200.0))
    data = prepare_run(_fake_run(t, tip, t, phi, np.full(t.size, 30e3)), metadata={})
    assert len(data.snaps) == 1
    snap = data.snaps[0]
    assert snap.sign == -1 and snap.after == snap.before + 1
    assert snap.sd_s == pytest.approx((1 / 30.0) / math.sqrt(12.0))
    assert t[snap.before] < snap.t_s < t[snap.after]


def test_a_swing_over_several_frames_is_one_snap_that_ends_when_the_tip_settles() -> None:
    t = np.arange(80) / 30.0
    phi = np.radians(30.0 * t)
    tip = 0.5 * phi.copy()
    k = 40
    swing = np.radians(200.0) * (1.0 - np.exp(-(t[k:] - t[k - 1]) / 0.05))
    tip[k:] += swing
    steps = detect_measured_snaps(
        t, phi, tip, np.zeros(t.size, dtype=bool), threshold_rad=math.radians(20.0)
    )
    assert len(steps) == 1
    assert steps[0].before == k - 1
    assert steps[0].settled > steps[0].after + 1


def test_no_measurement_is_refused() -> None:
    t = np.arange(20) / 30.0
    run = _fake_run(t, np.full(t.size, np.nan), t, np.zeros(t.size), np.full(t.size, 3e4))
    with pytest.raises(FitInputError, match="no tip measurements"):
        prepare_run(run, metadata={})


def test_no_field_is_refused() -> None:
    t = np.arange(20) / 30.0
    empty = np.zeros(0)
    with pytest.raises(FitInputError, match="no field messages"):
        prepare_run(_fake_run(t, np.zeros(t.size), empty, empty, empty), metadata={})


def test_too_few_samples_are_refused() -> None:
    t = np.arange(4) / 30.0
    with pytest.raises(FitInputError, match="at least"):
        prepare_run(_fake_run(t, np.zeros(4), t, np.zeros(4), np.full(4, 3e4)), metadata={})


def test_samples_before_the_first_field_message_are_dropped() -> None:
    t = np.arange(30) / 30.0
    ft = t[10:]
    data = prepare_run(
        _fake_run(t, np.zeros(30), ft, np.zeros(ft.size), np.full(ft.size, 3e4)), metadata={}
    )
    assert data.n == 20 and data.dropped_before_field == 10


def test_field_at_a_delay_interpolates_and_gives_the_rates() -> None:
    t = np.arange(30) / 30.0
    phi = np.radians(60.0) * t
    data = prepare_run(_fake_run(t, 0.5 * phi, t, phi, 2e4 + 1e3 * t), metadata={})
    p, m, dp, dm = data.field_at(0.01)
    inner = slice(2, -2)
    np.testing.assert_allclose(p[inner], np.radians(60.0) * (data.t_s[inner] - 0.01), atol=1e-9)
    # rates from nanosecond stamps: exact to the stamps' rounding
    np.testing.assert_allclose(dp[inner], np.radians(60.0), rtol=1e-6)
    np.testing.assert_allclose(dm[inner], 1e3, rtol=1e-6)


def test_blocks_follow_the_field_travel_and_time() -> None:
    t = np.arange(100) / 10.0
    phi = np.radians(np.concatenate([np.linspace(0, 90, 50), np.full(50, 90.0)]))
    blocks = block_index(t, phi, block_deg=30.0, block_s=1.5)
    assert blocks[0] == 0 and np.all(np.diff(blocks) >= 0)
    # about three blocks of travel, then blocks of 1.5 s at the constant field
    assert 2 <= blocks[49] <= 4
    assert blocks[-1] - blocks[50] >= 3
