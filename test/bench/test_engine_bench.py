"""The engine benchmark sections: their tables and the fold-against-n measurement.

Speed itself is never asserted (timing lives in `amscr bench`, not in tests).
"""

from __future__ import annotations

import pytest

from amscr_ros.bench import engine as bench_engine


def test_targets_table_has_both_engines_and_the_target() -> None:
    rows = [
        {"what": "map", "c": 0.1, "numpy": 2.0, "target": 0.15, "unit": "s", "met": True},
        {"what": "scan", "numpy": 1.0, "target": 0.2, "unit": "s", "met": False},
    ]
    lines = bench_engine._fmt_targets(rows)
    assert lines[0] == "| benchmark | compiled kernels | numpy path | target | met |"
    assert lines[2] == "| map | 0.1 s | 2 s | <= 0.15 s | yes |"
    assert lines[3] == "| scan | - | 1 s | <= 0.2 s | NO |"


def test_fold_location_is_measured_at_every_n() -> None:
    rows = bench_engine.bench_folds(quick=True)
    assert [r["n"] for r in rows] == [10, 100, 1000]
    assert all(r["found"] for r in rows)  # located exactly, not bracketed
    assert rows[-1]["snap_tip_deg"] == pytest.approx(89.435, abs=1e-3)
