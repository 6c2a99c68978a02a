"""The ROS-free hot paths of the rig nodes (``amscr bench --only rig``).

The predictor's update, the coil driver's request + step, the tracker per frame: what
each node costs before rclpy and DDS add theirs (see ``amscr bench --only nodes``).
"""

from __future__ import annotations

import time
from typing import Any

from amscr_ros.bench.common import BenchOptions, SectionResult
from amscr_ros.model import Robot, sweep_path


def bench_rig(quick: bool) -> list[dict[str, Any]]:
    """ROS-free hot paths of the nodes."""
    rows: list[dict[str, Any]] = []
    from amscr_ros.model.branches import BranchPredictor, load_or_build_table

    robot = Robot()
    table = load_or_build_table(robot)
    pred = BranchPredictor(robot, table=table)
    phis = sweep_path([0.0, 360.0, -360.0, 0.0], 0.5)
    for p in phis[:10]:
        pred.update(p, 30e3)
    t0 = time.perf_counter()
    for p in phis:
        pred.update(p, 30e3)
    rows.append(
        {
            "what": "predictor update (table + continuation at folds)",
            "time_us": (time.perf_counter() - t0) / phis.size * 1e6,
        }
    )
    try:
        from amscr_ros.rig import CoilDriver, make_backend

        drv = CoilDriver(make_backend("simulated"))
        drv.enable()
        k = 2000 if quick else 20000
        t0 = time.perf_counter()
        for i in range(k):
            t = i * 1e-3
            drv.request_field(30e3, 0.01 * i, t)
            drv.step(t)
        rows.append(
            {
                "what": "coil driver request + step (simulated backend)",
                "time_us": (time.perf_counter() - t0) / k * 1e6,
            }
        )
    except ImportError as err:  # pragma: no cover
        rows.append({"what": f"coil driver: not available ({err})", "time_us": float("nan")})
    try:
        from amscr_ros.bench.tracker import bench_tracker

        tb = bench_tracker(n_frames=50 if quick else 200)
        rows.append(
            {"what": "tracker per 640x480 frame (median)", "time_us": tb["median_ms"] * 1e3}
        )
        rows.append({"what": "tracker per 640x480 frame (p95)", "time_us": tb["p95_ms"] * 1e3})
    except ImportError as err:  # pragma: no cover
        rows.append({"what": f"tracker: not available ({err})", "time_us": float("nan")})
    return rows


def section_rig(options: BenchOptions) -> SectionResult:
    """The ROS-free hot paths of the nodes."""
    rows = bench_rig(options.quick)
    lines = ["## Hot paths of the rig nodes (no ROS)", "", "| path | time per call |", "|---|---|"]
    lines += [f"| {r['what']} | {r['time_us']:.1f} us |" for r in rows]
    return SectionResult(lines, rows)
