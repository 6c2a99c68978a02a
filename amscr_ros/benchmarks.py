"""``amscr bench``: what accuracy costs in time, measured on this machine.

Prints tables and writes a Markdown page (default docs/benchmarks.md) plus a PNG of
error against time. Sections (``--only``):

``targets``   the engine's speed targets of the issue (map, workspace, psi_tip scan,
              continuation step), each the median of several runs;
``baseline``  the reference approach (a general optimizer per map point, as the
              reference study did with fmincon) against this engine on the same grid;
              the optimizer runs on a random sample of grid points and is extrapolated;
``accuracy``  error of theta_max against the converged continuum value, and time, for
              n = 5 ... 640 and both discretizations; map resolution against workspace
              error;
``rig``       the ROS-free hot paths of the rig nodes (predictor update, coil driver
              step, tracker per frame);
``nodes``     the nodes as their own processes on loopback DDS: predictor latency and
              1 kHz throughput, coil driver request -> currents, tracker frame -> tip,
              recorder drops with frames at 30 fps (skipped, with a note, without rclpy).

Speed targets live here, not in unit tests.
"""

from __future__ import annotations

import functools
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy

from amscr_ros.model import (
    Pattern,
    Robot,
    energy_map,
    grid_deg,
    respond,
    scan_tip_angle,
    sweep_path,
    workspace,
)
from amscr_ros.model import energy as E
from amscr_ros.model.continuum import continuum_extreme
from amscr_ros.model.maps import trace_branch

SECTIONS = ("targets", "baseline", "accuracy", "rig", "nodes")


def machine() -> dict[str, Any]:
    """What this ran on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "load_1min": load,
        "date": time.strftime("%Y-%m-%d %H:%M"),
    }


def _median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    out = fn()  # warm-up (imports, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def bench_targets(quick: bool) -> list[dict[str, Any]]:
    robot = Robot()
    rep = 1 if quick else 3
    grid = grid_deg(-360.0, 360.0, 0.5, "map")
    rows: list[dict[str, Any]] = []
    t_map, _ = _median_time(lambda: energy_map(robot, grid, grid), rep)
    rows.append(
        {
            "what": "energy map 1441 x 1441 (0.5 deg, +-360 deg, n = 10)",
            "time": t_map,
            "target": 2.0,
            "unit": "s",
        }
    )
    t_ws, _ = _median_time(lambda: workspace(robot), 5 if quick else 20)
    rows.append(
        {
            "what": "workspace of one pattern (uniform)",
            "time": t_ws * 1e3,
            "target": 10.0,
            "unit": "ms",
        }
    )
    lin = robot.with_(pattern=Pattern("linear", np.radians(90.0)))
    t_ws2, _ = _median_time(lambda: workspace(lin), 5 if quick else 20)
    rows.append(
        {
            "what": "workspace of one pattern (linear 90 deg)",
            "time": t_ws2 * 1e3,
            "target": 10.0,
            "unit": "ms",
        }
    )
    tips = np.radians(np.arange(0.0, 180.0 + 0.05, 0.1))
    t_scan, _ = _median_time(lambda: scan_tip_angle(robot, tips), rep)
    rows.append(
        {
            "what": "psi_tip scan 0..180 deg in 0.1 deg (1801 workspaces)",
            "time": t_scan,
            "target": 2.0,
            "unit": "s",
        }
    )
    phis = sweep_path([0.0, 360.0, -360.0, 0.0], 0.5)
    t_resp, _ = _median_time(lambda: respond(robot, phis), rep + 2)
    rows.append(
        {
            "what": f"continuation step, amortized ({phis.size}-step reference sweep)",
            "time": t_resp / phis.size * 1e6,
            "target": 20.0,
            "unit": "us",
        }
    )
    for r in rows:
        r["met"] = r["time"] <= r["target"]
    return rows


def bench_baseline(points: int, quick: bool) -> dict[str, Any]:
    """A general optimizer per grid point (SLSQP with the tip held, straight start)."""
    from scipy.optimize import minimize as general_minimize

    robot = Robot()
    grid = grid_deg(-360.0, 360.0, 0.5, "map")
    total_points = grid.size**2
    rng = np.random.default_rng(20261213)
    ij = rng.integers(0, grid.size, size=(points, 2))
    mu = robot.lam * robot.weights / robot.n**2
    n = robot.n
    energies = np.empty(points)

    def f(x: np.ndarray, tip: float, alpha: np.ndarray) -> float:
        th = np.append(x, tip)[None, :]
        return float(E.total_energy(th, alpha, mu)[0])

    def jac(x: np.ndarray, tip: float, alpha: np.ndarray) -> np.ndarray:
        th = np.append(x, tip)[None, :]
        return E.gradient(th, alpha, mu)[0, :-1]

    t0 = time.perf_counter()
    for k, (i, j) in enumerate(ij):
        tip, phi = grid[i], grid[j]
        alpha = (phi - robot.psi)[None, :]
        res = general_minimize(
            f,
            np.zeros(n - 1),
            args=(tip, alpha),
            jac=jac,
            method="SLSQP",
            options={"ftol": 1e-12, "maxiter": 500},
        )
        energies[k] = res.fun
    t_sample = time.perf_counter() - t0
    per_point = t_sample / points
    t_engine, emap = _median_time(lambda: energy_map(robot, grid, grid), 1)
    mine = emap.total[ij[:, 0], ij[:, 1]]
    lower = np.sum(energies < mine - 1e-9)
    return {
        "points": points,
        "per_point_ms": per_point * 1e3,
        "extrapolated_s": per_point * total_points,
        "engine_s": t_engine,
        "ratio": per_point * total_points / t_engine,
        "max_energy_difference": float(np.max(np.abs(energies - mine))),
        "baseline_lower_count": int(lower),
        "baseline_higher_count": int(np.sum(energies > mine + 1e-9)),
        "grid": f"{grid.size} x {grid.size}",
    }


def bench_accuracy(quick: bool) -> dict[str, Any]:
    robot = Robot()
    ns = (5, 10, 20, 40, 80, 160) if quick else (5, 10, 20, 40, 80, 160, 320, 640)
    t0 = time.perf_counter()
    levels = (320, 640) if quick else (640, 1280)
    reference = continuum_extreme(robot, n_levels=levels)
    t_ref = time.perf_counter() - t0
    rows = []
    for disc in ("paper", "trapezoid"):
        for n in ns:
            r = robot.with_(n=n, discretization=disc)
            reps = 3 if n <= 80 else 1
            t, ws = _median_time(functools.partial(workspace, r), reps)
            rows.append(
                {
                    "discretization": disc,
                    "n": n,
                    "time_ms": t * 1e3,
                    "theta_max_deg": float(np.degrees(ws.max_plus)),
                    "error_deg": float(abs(np.degrees(ws.max_plus - reference))),
                }
            )
    exact = workspace(robot).max_plus
    maps = []
    for step in (4.0, 2.0, 1.0) if quick else (4.0, 2.0, 1.0, 0.5):
        grid = grid_deg(-360.0, 360.0, step, "map")
        t, emap = _median_time(functools.partial(energy_map, robot, grid, grid), 1)
        _, tips, end = trace_branch(emap)
        maps.append(
            {
                "step_deg": step,
                "time_s": t,
                "theta_max_deg": float(np.degrees(tips.max())),
                "error_deg": float(abs(np.degrees(tips.max() - exact))),
                "snap_phi_deg": float(np.degrees(end)),
            }
        )
    return {
        "continuum_deg": float(np.degrees(reference)),
        "continuum_levels": levels,
        "continuum_time_s": t_ref,
        "rows": rows,
        "maps": maps,
        "engine_theta_max_deg": float(np.degrees(exact)),
    }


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
        from amscr_ros.rig.backend import make_backend
        from amscr_ros.rig.driver import CoilDriver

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
        from amscr_ros.rig.tracker_bench import bench_tracker

        tb = bench_tracker(n_frames=50 if quick else 200)
        rows.append(
            {"what": "tracker per 640x480 frame (median)", "time_us": tb["median_ms"] * 1e3}
        )
        rows.append({"what": "tracker per 640x480 frame (p95)", "time_us": tb["p95_ms"] * 1e3})
    except ImportError as err:  # pragma: no cover
        rows.append({"what": f"tracker: not available ({err})", "time_us": float("nan")})
    return rows


def _fmt_targets(rows: list[dict[str, Any]]) -> list[str]:
    out = ["| benchmark | measured | target | met |", "|---|---|---|---|"]
    for r in rows:
        out.append(
            f"| {r['what']} | {r['time']:.3g} {r['unit']} | <= {r['target']:g} {r['unit']} | "
            f"{'yes' if r['met'] else 'NO'} |"
        )
    return out


def run_benchmarks(
    *,
    out_md: Path,
    quick: bool = False,
    baseline_points: int = 400,
    echo: bool = True,
    sections: list[str] | None = None,
) -> dict[str, Any]:
    """Run the benchmark sections, print tables, write the Markdown page and the PNG."""
    from amscr_ros.cli import CliError

    chosen = list(sections or SECTIONS)
    bad = [s for s in chosen if s not in SECTIONS]
    if bad:
        raise CliError(f"unknown benchmark section(s) {bad}; known: {', '.join(SECTIONS)}")
    info = machine()
    result: dict[str, Any] = {"machine": info}
    md = [
        "# Benchmarks: what accuracy costs in time",
        "",
        f"Generated by `amscr bench{' --quick' if quick else ''}` on {info['cpu']} "
        f"({info['cores']} cores, Python {info['python']}, numpy {info['numpy']}, "
        f"scipy {info['scipy']}), {info['date']}, 1-minute load {info['load_1min']:.2f}. "
        "Re-run it to reproduce; times are medians of repeated runs "
        "and vary with the load of the machine.",
        "",
    ]

    def say(lines: list[str]) -> None:
        md.extend(lines + [""])
        if echo:
            print("\n".join(lines) + "\n", flush=True)

    if "targets" in chosen:
        rows = bench_targets(quick)
        result["targets"] = rows
        say(["## Speed targets of the engine", ""] + _fmt_targets(rows))
    if "baseline" in chosen:
        b = bench_baseline(baseline_points if not quick else min(baseline_points, 100), quick)
        result["baseline"] = b
        say(
            [
                "## Reference approach vs this engine (same map grid)",
                "",
                "The reference study minimized each grid point with a general constrained "
                "optimizer (MATLAB fmincon) from a straight start, about one hour per pattern on "
                "an i7-9700K. Here the same per-point approach is scipy.optimize.minimize "
                "(SLSQP, analytic gradient, tip held) on a random "
                f"sample of {b['points']} points of the {b['grid']} grid, "
                "extrapolated to the whole grid.",
                "",
                "| approach | time for the full map | per point |",
                "|---|---|---|",
                "| general optimizer per point (extrapolated) | "
                f"{b['extrapolated_s']:.0f} s | {b['per_point_ms']:.2f} ms |",
                "| this engine (batched Newton, continuation in tip angle) | "
                f"{b['engine_s']:.2f} s | "
                f"{b['engine_s'] / (1441**2) * 1e6:.2f} us |",
                "",
                f"Speed-up: **{b['ratio']:.0f}x**. Largest energy difference on the sample: "
                f"{b['max_energy_difference']:.2e} (dimensionless); "
                f"the optimizer found a lower energy at {b['baseline_lower_count']} "
                f"and a higher one at {b['baseline_higher_count']} of the points.",
            ]
        )
    if "accuracy" in chosen:
        a = bench_accuracy(quick)
        result["accuracy"] = a
        lines = [
            "## Accuracy against cost",
            "",
            "Error of theta_max+ of the calibrated conventional robot against the continuum value "
            f"{a['continuum_deg']:.6f} deg (Richardson extrapolation of the second-order "
            f"discretization at n = {a['continuum_levels'][0]} and {a['continuum_levels'][1]}, "
            f"{a['continuum_time_s']:.1f} s).",
            "",
            "| discretization | n | theta_max+ (deg) | error (deg) | time per workspace (ms) |",
            "|---|---|---|---|---|",
        ]
        for r in a["rows"]:
            lines.append(
                f"| {r['discretization']} | {r['n']} | {r['theta_max_deg']:.5f} | "
                f"{r['error_deg']:.2e} | {r['time_ms']:.2f} |"
            )
        lines += [
            "",
            "Map resolution against workspace error (theta_max+ read off the map by following its "
            f"valley, against the engine's {a['engine_theta_max_deg']:.5f} deg at n = 10):",
            "",
            "| map step (deg) | map time (s) | theta_max+ from the map (deg) | error (deg) "
            "| valley ends at phi (deg) |",
            "|---|---|---|---|---|",
        ]
        for m in a["maps"]:
            lines.append(
                f"| {m['step_deg']:g} | {m['time_s']:.2f} | {m['theta_max_deg']:.4f} | "
                f"{m['error_deg']:.4f} | {m['snap_phi_deg']:.1f} |"
            )
        from amscr_ros.plots import plot_accuracy_cost

        png = plot_accuracy_cost(a["rows"], out_md.parent / "accuracy_cost.png")
        lines += ["", f"![error against time]({png.name})"]
        say(lines)
    if "rig" in chosen:
        rows = bench_rig(quick)
        result["rig"] = rows
        say(
            ["## Hot paths of the rig nodes (no ROS)", "", "| path | time per call |", "|---|---|"]
            + [f"| {r['what']} | {r['time_us']:.1f} us |" for r in rows]
        )
    if "nodes" in chosen:
        try:
            from amscr_ros.nodes.bench import bench_nodes
        except ImportError as err:
            if sections:
                raise CliError(f"node benchmarks need rclpy and the nodes ({err})") from err
            say(
                [
                    "## Node round trips on loopback (ROS 2)",
                    "",
                    f"Not run: rclpy is not importable here ({err}).",
                ]
            )
            rows = []
        else:
            rows = bench_nodes(quick=quick)
        if rows:
            result["nodes"] = rows
            say(
                [
                    "## Node round trips on loopback (ROS 2)",
                    "",
                    "Each node runs as its own process with its config file; a measuring node in "
                    "the bench process sends the inputs and times the outputs "
                    "(loopback DDS, a private domain).",
                    "",
                    "| measurement | value | target | met |",
                    "|---|---|---|---|",
                ]
                + [f"| {r['what']} | {r['value']} | {r['target']} | {r['met']} |" for r in rows]
            )
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text("\n".join(md) + "\n")
    if echo:
        print(f"wrote {out_md}", file=sys.stderr)
    result["page"] = str(out_md)
    return result
