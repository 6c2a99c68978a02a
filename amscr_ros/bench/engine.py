"""Engine benchmarks: the speed targets, the reference approach, accuracy against cost.

Sections (``amscr bench --only NAME``), all writing their blocks into docs/benchmarks.md:

``targets``   the engine's speed targets (map, workspace, psi_tip scan, continuation
              step), each the median of several runs;
``baseline``  the reference approach (a general optimizer per map point, as the
              reference study did with fmincon) against this engine on the same grid;
              the optimizer runs on a random sample of grid points and is extrapolated;
``accuracy``  error of theta_max against the converged continuum value, and time, for
              n = 5 ... 640 and both discretizations; map resolution against workspace
              error (and a PNG of error against time beside the page).
"""

from __future__ import annotations

import functools
import time
from typing import Any

import numpy as np

from amscr_ros.bench.common import BenchOptions, SectionResult, median_time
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


def bench_targets(quick: bool) -> list[dict[str, Any]]:
    robot = Robot()
    rep = 1 if quick else 3
    grid = grid_deg(-360.0, 360.0, 0.5, "map")
    rows: list[dict[str, Any]] = []
    t_map, _ = median_time(lambda: energy_map(robot, grid, grid), rep)
    rows.append(
        {
            "what": "energy map 1441 x 1441 (0.5 deg, +-360 deg, n = 10)",
            "time": t_map,
            "target": 2.0,
            "unit": "s",
        }
    )
    t_ws, _ = median_time(lambda: workspace(robot), 5 if quick else 20)
    rows.append(
        {
            "what": "workspace of one pattern (uniform)",
            "time": t_ws * 1e3,
            "target": 10.0,
            "unit": "ms",
        }
    )
    lin = robot.with_(pattern=Pattern("linear", np.radians(90.0)))
    t_ws2, _ = median_time(lambda: workspace(lin), 5 if quick else 20)
    rows.append(
        {
            "what": "workspace of one pattern (linear 90 deg)",
            "time": t_ws2 * 1e3,
            "target": 10.0,
            "unit": "ms",
        }
    )
    tips = np.radians(np.arange(0.0, 180.0 + 0.05, 0.1))
    t_scan, _ = median_time(lambda: scan_tip_angle(robot, tips), rep)
    rows.append(
        {
            "what": "psi_tip scan 0..180 deg in 0.1 deg (1801 workspaces)",
            "time": t_scan,
            "target": 2.0,
            "unit": "s",
        }
    )
    phis = sweep_path([0.0, 360.0, -360.0, 0.0], 0.5)
    t_resp, _ = median_time(lambda: respond(robot, phis), rep + 2)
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
    t_engine, emap = median_time(lambda: energy_map(robot, grid, grid), 1)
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
            t, ws = median_time(functools.partial(workspace, r), reps)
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
        t, emap = median_time(functools.partial(energy_map, robot, grid, grid), 1)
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


def _fmt_targets(rows: list[dict[str, Any]]) -> list[str]:
    out = ["| benchmark | measured | target | met |", "|---|---|---|---|"]
    for r in rows:
        out.append(
            f"| {r['what']} | {r['time']:.3g} {r['unit']} | <= {r['target']:g} {r['unit']} | "
            f"{'yes' if r['met'] else 'NO'} |"
        )
    return out


def section_targets(options: BenchOptions) -> SectionResult:
    """The engine's speed targets."""
    rows = bench_targets(options.quick)
    return SectionResult(["## Speed targets of the engine", "", *_fmt_targets(rows)], rows)


def section_baseline(options: BenchOptions) -> SectionResult:
    """The reference approach (a general optimizer per map point) against this engine."""
    quick, baseline_points = options.quick, options.baseline_points
    b = bench_baseline(baseline_points if not quick else min(baseline_points, 100), quick)
    lines = [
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
    return SectionResult(lines, b)


def section_accuracy(options: BenchOptions) -> SectionResult:
    """Accuracy against cost: discretizations and map resolutions."""
    quick = options.quick
    a = bench_accuracy(quick)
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

    png = plot_accuracy_cost(a["rows"], options.docs_dir / "accuracy_cost.png")
    lines += ["", f"![error against time]({png.name})"]
    return SectionResult(lines, a)
