"""bench/nodes (``amscr bench --only nodes``).

The pure helpers, and the rows of a quick run (slow). No test asserts a time: the numbers
depend on the machine and its load.
"""

from __future__ import annotations

import itertools
import math
import threading

import numpy as np
import pytest

pytest.importorskip("rclpy")

from amscr_ros.bench import nodes as bench  # noqa: E402
from amscr_ros.rig.coils import in_plane_field, limit_currents, load_rig_config  # noqa: E402

pytestmark = pytest.mark.ros

KEYS = {"what", "value", "target", "met"}


def test_latency_summary_in_ms_and_empty() -> None:
    s = bench.latency_summary([1e6 * k for k in range(1, 101)])  # 1 .. 100 ms in ns
    assert s["n"] == 100
    assert s["median_ms"] == pytest.approx(50.5)
    assert s["p95_ms"] == pytest.approx(np.percentile(np.arange(1, 101), 95))
    assert s["max_ms"] == pytest.approx(100.0)
    assert bench.latency_summary([2e6, math.nan, None])["n"] == 1  # type: ignore[list-item]
    empty = bench.latency_summary([])
    assert empty["n"] == 0 and math.isnan(empty["median_ms"]) and math.isnan(empty["p95_ms"])


def test_assign_latencies_first_output_reflecting_the_command_or_a_later_one() -> None:
    send = [0, 10, 20, 30, 40]
    # output at 15 reflects command 1 (so 0 too), at 25 still 1, at 47 command 3
    # (2 superseded), 4 never
    receipts = [(5, -1), (15, 1), (25, 1), (47, 3)]
    assert bench.assign_latencies(send, receipts) == [15, 5, 27, 17, None]
    assert bench.assign_latencies(send, []) == [None] * 5
    assert bench.assign_latencies([], [(1, 0)]) == []


def test_decode_direction_index_inverts_the_drivers_currents() -> None:
    rig = load_rig_config(None)
    k_matrix = rig.calibration.matrix
    modulus = 4096
    step = 2.0 * math.pi / modulus
    for k in (1, 2, 100, 2047, 3100, 4095):
        requested = limit_currents(
            rig.calibration.currents(in_plane_field(30_000.0, k * step)), rig.current_limit_a
        ).currents_a
        assert bench.decode_direction_index(requested, k_matrix, step, modulus) == k
    # saturated: scaled as a whole vector, direction (and so the index) kept
    big = limit_currents(rig.calibration.currents(in_plane_field(80_000.0, 7 * step)), 1.0)
    assert (
        big.saturated
        and bench.decode_direction_index(big.currents_a, k_matrix, step, modulus) == 7
    )
    assert (
        bench.decode_direction_index([0.0, 0.0, 0.0], k_matrix, step, modulus) is None
    )  # no request yet


def test_the_harness_starts_nodes_through_bringup() -> None:
    import amscr_ros.bringup as bringup

    assert bench.NodeProcess is bringup.NodeProcess and bench.domain_id is bringup.domain_id


def test_wait_treats_an_exception_in_its_condition_as_not_yet() -> None:
    calls = iter([FileNotFoundError("not written yet"), ValueError("half a file"), 0, 7])

    def condition() -> int:
        item = next(calls)
        if isinstance(item, Exception):
            raise item
        return item

    assert bench._wait(condition, timeout=30.0, poll=0.0)
    assert not bench._wait(lambda: 1 / 0, timeout=0.05, poll=0.01)


def test_row_met_values() -> None:
    assert bench.row("a", "1 ms", "<= 2 ms", True) == {
        "what": "a",
        "value": "1 ms",
        "target": "<= 2 ms",
        "met": "yes",
    }
    assert bench.row("a", "3 ms", "<= 2 ms", False)["met"] == "no"
    assert bench.row("a", "3 ms")["met"] == "n/a" and bench.row("a", "3 ms")["target"] == "-"


def test_paced_calls_in_order_and_stops() -> None:
    seen: list[int] = []
    times = bench.paced(2000.0, 20, seen.append)
    assert seen == list(range(20)) and len(times) == 20
    assert all(b >= a for a, b in itertools.pairwise(times))
    stop = threading.Event()
    stop.set()
    assert bench.paced(1000.0, 5, seen.append, stop) == []


@pytest.mark.slow
def test_bench_nodes_quick_gives_well_formed_rows() -> None:
    rows = bench.bench_nodes(quick=True)
    assert rows and all(set(r) == KEYS for r in rows)
    assert all(isinstance(r[k], str) and r[k] for r in rows for k in KEYS)
    assert all(r["met"] in ("yes", "no", "n/a") for r in rows)
    assert rows[0]["what"] == "load average (1 min)"
    failed = [r for r in rows if r["what"].endswith(": failed")]
    assert not failed, failed
    whats = " ".join(r["what"] for r in rows)
    for part in (
        "loopback floor",
        "predictor latency",
        "predictor throughput",
        "coil driver latency",
        "coil driver keeps up",
        "tracker measure_tip",
        "tracker node",
        "recorder (zstd): drops",
    ):
        assert part in whats
    # every row with a target says whether it was met
    assert all(r["met"] in ("yes", "no") for r in rows if r["target"] != "-")
    assert not list(bench.bag_root().glob("run_*"))  # the bags were deleted
