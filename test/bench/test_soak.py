"""bench/soak (``amscr bench --only soak``): the pure helpers, and a short run (slow).

No test asserts a time or a rate: those depend on the machine and its load.
"""

from __future__ import annotations

import math

import pytest

pytest.importorskip("rclpy")

from amscr_ros.bench import soak  # noqa: E402
from amscr_ros.bench.common import BenchOptions  # noqa: E402

pytestmark = pytest.mark.ros


def test_unwrap_index_finds_the_newest_request_with_that_direction() -> None:
    assert soak.unwrap_index(5, 5) == 5
    assert soak.unwrap_index(5, 4096 + 7) == 4096 + 5
    assert soak.unwrap_index(4095, 4096 + 2) == 4095  # the previous turn
    assert soak.unwrap_index(3, 2 * 4096 + 3) == 2 * 4096 + 3


def test_receipts_of_any_order_reflect_everything_up_to_the_newest_seen() -> None:
    send = [0, 10, 20, 30]
    # a receipt at 25 reflecting request 2, then one at 26 reflecting only 1 (older data)
    assert soak.assign_from_receipts(send, [(26, 1), (25, 2)]) == [25, 15, 5, None]
    assert soak.assign_from_receipts(send, []) == [None] * 4


def test_growth_loss_and_drift_of_a_result() -> None:
    r = soak.SoakResult(
        duration_s=200.0,
        rate_hz=1000.0,
        warmup_s=60.0,
        sent=200_000,
        currents=199_900,
        unreflected=10,
        missing=50,
        rss_mb=[(float(t), 100.0 + (0.5 if t >= 170 else 0.0)) for t in range(1, 201)],
        minutes=[
            {"t0_s": 0.0, "median_ms": 9.0},
            {"t0_s": 60.0, "median_ms": 1.0},
            {"t0_s": 120.0, "median_ms": 1.5},
        ],
    )
    assert r.rss_growth_mb() == pytest.approx(0.5)
    assert r.currents_rate_hz == pytest.approx(999.5)
    assert r.request_loss == pytest.approx(0.00025)
    assert r.drift_ms() == pytest.approx(0.5)  # the warm-up minute is not the reference
    d = r.as_dict()
    assert d["rss_growth_mb"] == pytest.approx(0.5) and d["requests_sent"] == 200_000
    empty = soak.SoakResult(
        duration_s=0.0, rate_hz=1000.0, warmup_s=0.0, sent=0, currents=0, unreflected=0
    )
    assert math.isnan(empty.rss_growth_mb()) and math.isnan(empty.drift_ms())


def test_warmup_is_a_minute_or_a_tenth_of_a_short_run() -> None:
    assert soak.warmup_s(600.0) == 60.0
    assert soak.warmup_s(30.0) == pytest.approx(3.0)


@pytest.mark.slow
def test_a_short_soak_gives_a_complete_block(tmp_path) -> None:
    out = soak.section_soak(BenchOptions(extra={"soak_s": 10.0}, docs_dir=tmp_path))
    text = "\n".join(out.lines)
    assert "driver memory growth" in text and "/coils/currents received" in text
    assert out.data["requests_sent"] == pytest.approx(10_000, rel=0.01)
    assert out.data["rss_mb"], "the driver's RSS was sampled"
    assert out.data["currents_received"] > 0


def test_windows_leave_out_a_short_tail() -> None:
    rate = 100.0
    send = [int(k * 1e7) for k in range(240)]  # 2.4 s at 100 Hz: two full 1 s windows
    lat = [int(1e6)] * 200 + [None] * 40  # 1 ms, then the tail never reflected
    rows = soak._minutes(send, lat, 0, 1.0, rate)
    assert [r["t0_s"] for r in rows] == [0.0, 1.0]
    assert rows[0]["median_ms"] == pytest.approx(1.0) and rows[1]["unreflected"] == 0
