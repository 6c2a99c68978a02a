"""Engine benchmarks: the speed targets, the reference approach, accuracy against cost.

Sections (``amscr bench --only NAME``), all writing their blocks into docs/benchmarks.md;
each measures the compiled kernels (``c``) and the numpy path (``numpy``) side by side in
the same run (:mod:`amscr_ros.model.accel`):

``targets``   the engine's speed targets (issue 9: map, the whole ``amscr map`` command,
              workspace, psi_tip scan, continuation step), each the median of several
              runs, and the cost of locating a fold against n (linear);
``baseline``  the reference approach (a general optimizer per map point, as the
              reference study did with fmincon) against both engines on the same grid;
              the optimizer runs on a random sample of grid points and is extrapolated;
``accuracy``  error of theta_max against the converged continuum value, and time, for
              n = 5 ... 640 and both discretizations; map resolution against workspace
              error (and a PNG of error against time beside the page).
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from amscr_ros.bench.common import BenchOptions, SectionResult, median_time
from amscr_ros.model import (
    Pattern,
    Robot,
    accel,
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

ENGINES = ("c", "numpy")


def _engines() -> tuple[str, ...]:
    """The engines to measure here (the numpy path alone when the kernels are not built)."""
    return ENGINES if accel.compiled() is not None else ("numpy",)


def _both(
    make: Callable[[str], Callable[[], Any]], repeats: dict[str, int]
) -> dict[str, tuple[float, Any]]:
    """{engine: (median seconds, last result)} of ``make(engine)()``."""
    return {e: median_time(make(e), repeats[e]) for e in _engines()}


def _map_command_s(engine: str, repeats: int) -> float:
    """Median wall time (s) of the whole ``amscr map --no-plot`` command in a fresh process."""
    env = {k: v for k, v in os.environ.items() if k != "_ROS_WHEELS_BOOTSTRAP_COMPLETE"}
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "amscr_ros.cli", "map", "--no-plot", "--no-progress"]
        argv += ["--json", "--out", tmp, "--engine", engine]
        for _ in range(repeats + 1):  # the first run warms the file cache
            t0 = time.perf_counter()
            subprocess.run(argv, env=env, check=True, capture_output=True, timeout=600)
            times.append(time.perf_counter() - t0)
    return float(np.median(times[1:]))


def _workspace_of(robot: Robot, engine: str) -> Callable[[], Any]:
    return functools.partial(workspace, robot, engine=engine)


def bench_targets(quick: bool) -> dict[str, Any]:
    robot = Robot()
    grid = grid_deg(-360.0, 360.0, 0.5, "map")
    lin = robot.with_(pattern=Pattern("linear", np.radians(90.0)))
    tips = np.radians(np.arange(0.0, 180.0 + 0.05, 0.1))
    phis = sweep_path([0.0, 360.0, -360.0, 0.0], 0.5)
    few = 1 if quick else 3
    rows: list[dict[str, Any]] = []

    def row(what: str, times: dict[str, float], target: float, unit: str) -> None:
        rows.append({"what": what, **times, "target": target, "unit": unit})

    m = _both(
        lambda e: functools.partial(energy_map, robot, grid, grid, engine=e),
        {"c": 2 if quick else 5, "numpy": 1},
    )
    what = "energy map 1441 x 1441 (0.5 deg, +-360 deg, n = 10), compute"
    row(what, {e: v[0] for e, v in m.items()}, 0.15, "s")
    row(
        "the whole `amscr map --no-plot` command (imports, map, sweep, NPZ)",
        {e: _map_command_s(e, 1 if quick or e == "numpy" else 3) for e in _engines()},
        1.5,
        "s",
    )
    for label, pat in (("uniform", robot), ("linear 90 deg", lin)):
        w = _both(
            functools.partial(_workspace_of, pat),
            {"c": 20 if quick else 100, "numpy": 5 if quick else 20},
        )
        what = f"workspace of one pattern ({label})"
        row(what, {e: v[0] * 1e3 for e, v in w.items()}, 2.0, "ms")
    s = _both(
        lambda e: functools.partial(scan_tip_angle, robot, tips, engine=e), {"c": few, "numpy": 1}
    )
    what = "psi_tip scan 0..180 deg in 0.1 deg (1801 workspaces)"
    row(what, {e: v[0] for e, v in s.items()}, 0.2, "s")
    st = _both(
        lambda e: functools.partial(respond, robot, phis, engine=e),
        {"c": 5 if quick else 20, "numpy": few},
    )
    row(
        f"continuation step, amortized ({phis.size}-step reference sweep, 4 snaps)",
        {e: v[0] / phis.size * 1e6 for e, v in st.items()},
        5.0,
        "us",
    )
    for entry in rows:
        best = entry.get("c", entry.get("numpy"))
        entry["met"] = best <= entry["target"]
    # the same numbers from both engines (what the tests assert, seen here once more)
    agree = {}
    if "c" in m:
        agree["map_energy"] = float(np.max(np.abs(m["c"][1].total - m["numpy"][1].total)))
        gap = s["c"][1].workspaces.max_minus - s["numpy"][1].workspaces.max_minus
        agree["scan_max_minus_deg"] = float(np.degrees(np.nanmax(np.abs(gap))))
        agree["sweep_theta"] = float(np.max(np.abs(st["c"][1].theta - st["numpy"][1].theta)))
    return {"rows": rows, "agree": agree, "folds": bench_folds(quick)}


def bench_folds(quick: bool) -> list[dict[str, Any]]:
    """Locating a fold against n: the fold system's Newton (O(n) a step), and a workspace."""
    from amscr_ros.model.continuation import _Path, follow, solve_fold

    rows = []
    for n in (10, 100, 1000) if quick else (10, 100, 1000, 10000):
        robot = Robot(n=n, discretization="trapezoid")
        ws = workspace(robot)
        # the last 2 deg sample before the + snap, and the segment from it to past the fold
        lam = np.full(1, robot.lam)
        ramp = follow(
            np.zeros(n), robot.psi, robot.weights, np.zeros(21), np.linspace(0.0, robot.lam, 21)
        )
        phis = np.arange(0.0, ws.snap_plus_phi, np.radians(2.0))
        path = follow(ramp.theta[-1], robot.psi, robot.weights, phis, np.full(phis.size, lam[0]))
        end = np.array([ws.snap_plus_phi + 0.01])
        seg = _Path(phis[-1:], lam, end, lam, robot.psi[None, :], robot.weights, n)
        fold_call = functools.partial(
            solve_fold, path.theta[-1][None, :], np.zeros(1), seg, np.zeros(1, np.int64)
        )
        t_fold, res = median_time(fold_call, 2 if n >= 10000 else 5)
        t_ws = {
            e: median_time(functools.partial(workspace, robot, engine=e), 1 if n >= 1000 else 3)[0]
            for e in _engines()
        }
        rows.append(
            {
                "n": n,
                "fold_ms": t_fold * 1e3,
                "fold_us_per_segment": t_fold / n * 1e6,
                "found": bool(res[2][0]),
                "snap_tip_deg": float(np.degrees(ws.snap_plus_tip)),
                **{f"workspace_ms_{e}": v * 1e3 for e, v in t_ws.items()},
            }
        )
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
    out: dict[str, Any] = {
        "points": points,
        "per_point_ms": per_point * 1e3,
        "extrapolated_s": per_point * total_points,
        "grid": f"{grid.size} x {grid.size}",
        "engines": {},
    }
    for e in _engines():
        t_engine, emap = median_time(
            functools.partial(energy_map, robot, grid, grid, engine=e), 1 if e == "numpy" else 3
        )
        mine = emap.total[ij[:, 0], ij[:, 1]]
        out["engines"][e] = {
            "engine_s": t_engine,
            "ratio": per_point * total_points / t_engine,
            "max_energy_difference": float(np.max(np.abs(energies - mine))),
            "baseline_lower_count": int(np.sum(energies < mine - 1e-9)),
            "baseline_higher_count": int(np.sum(energies > mine + 1e-9)),
        }
    return out


def bench_accuracy(quick: bool) -> dict[str, Any]:
    robot = Robot()
    ns = (5, 10, 20, 40, 80, 160) if quick else (5, 10, 20, 40, 80, 160, 320, 640)
    t0 = time.perf_counter()
    levels = (320, 640) if quick else (640, 1280)
    reference = continuum_extreme(robot, n_levels=levels)
    t_ref = time.perf_counter() - t0
    rows = []
    largest_gap = 0.0
    for disc in ("paper", "trapezoid"):
        for n in ns:
            r = robot.with_(n=n, discretization=disc)
            runs = {
                e: median_time(functools.partial(workspace, r, engine=e), 3 if n <= 80 else 1)
                for e in _engines()
            }
            ws = runs[_engines()[0]][1]
            if len(runs) > 1:
                largest_gap = max(
                    largest_gap, abs(runs["c"][1].max_plus - runs["numpy"][1].max_plus)
                )
            rows.append(
                {
                    "discretization": disc,
                    "n": n,
                    "time_ms": runs[_engines()[0]][0] * 1e3,
                    **{f"time_ms_{e}": v[0] * 1e3 for e, v in runs.items()},
                    "theta_max_deg": float(np.degrees(ws.max_plus)),
                    "error_deg": float(abs(np.degrees(ws.max_plus - reference))),
                }
            )
    exact = workspace(robot).max_plus
    maps = []
    for step in (4.0, 2.0, 1.0) if quick else (4.0, 2.0, 1.0, 0.5):
        grid = grid_deg(-360.0, 360.0, step, "map")
        runs = {
            e: median_time(functools.partial(energy_map, robot, grid, grid, engine=e), 1)
            for e in _engines()
        }
        _, tips, end = trace_branch(runs[_engines()[0]][1])
        maps.append(
            {
                "step_deg": step,
                "time_s": runs[_engines()[0]][0],
                **{f"time_s_{e}": v[0] for e, v in runs.items()},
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
        "engines_largest_gap_deg": float(np.degrees(largest_gap)),
    }


def _cell(r: dict[str, Any], engine: str, unit: str) -> str:
    return f"{r[engine]:.3g} {unit}" if engine in r else "-"


def _fmt_targets(rows: list[dict[str, Any]]) -> list[str]:
    out = [
        "| benchmark | compiled kernels | numpy path | target | met |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['what']} | {_cell(r, 'c', r['unit'])} | {_cell(r, 'numpy', r['unit'])} | "
            f"<= {r['target']:g} {r['unit']} | {'yes' if r['met'] else 'NO'} |"
        )
    return out


def section_targets(options: BenchOptions) -> SectionResult:
    """The engine's speed targets, both engines; the cost of a fold against n."""
    t = bench_targets(options.quick)
    info = accel.engine_info()
    threads = f"{info.get('procs', 1)} threads" if info.get("openmp") else "one thread"
    lines = [
        "## Speed targets of the engine",
        "",
        "Targets of issue 9, met by the compiled kernels (`c`: C, "
        f"{threads}, SIMD; amscr_ros/model/_kernels.c); the numpy path they replace (the "
        "reference the tests compare against) beside them. Medians of repeated runs.",
        "",
        *_fmt_targets(t["rows"]),
    ]
    if t["agree"]:
        a = t["agree"]
        lines += [
            "",
            "Both engines give the same numbers (the tests assert it): largest difference "
            f"of the map's energies {a['map_energy']:.1e}, of the scan's theta_max- "
            f"{a['scan_max_minus_deg']:.1e} deg, of the reference sweep's angles "
            f"{a['sweep_theta']:.1e} rad.",
        ]
    engines = _engines()
    lines += [
        "",
        "Locating a fold against n (trapezoid, the + snap of the calibrated robot): the fold "
        "system's Newton from the last sample before it (numpy; the kernels run the same "
        "iteration), O(n) per step, and a whole workspace:",
        "",
        "| n | locate the fold (ms) | per segment (us) | snap tip (deg) | "
        + " | ".join(f"workspace, {e} (ms)" for e in engines)
        + " |",
        "|---|---|---|---|" + "---|" * len(engines),
    ]
    for r in t["folds"]:
        cells = " | ".join(f"{r[f'workspace_ms_{e}']:.3g}" for e in engines)
        lines.append(
            f"| {r['n']} | {r['fold_ms']:.3g} | {r['fold_us_per_segment']:.3g} | "
            f"{r['snap_tip_deg']:.4f}{'' if r['found'] else ' (bracketed)'} | {cells} |"
        )
    return SectionResult(lines, t)


def section_baseline(options: BenchOptions) -> SectionResult:
    """The reference approach (a general optimizer per map point) against both engines."""
    quick, baseline_points = options.quick, options.baseline_points
    b = bench_baseline(baseline_points if not quick else min(baseline_points, 100), quick)
    labels = {
        "c": "compiled kernels (SIMD Newton, continuation in the tip angle)",
        "numpy": "numpy path (batched Newton, continuation in the tip angle)",
    }
    lines = [
        "## Reference approach vs this engine (same map grid)",
        "",
        "The reference study minimized each grid point with a general constrained "
        "optimizer (MATLAB fmincon) from a straight start, about one hour per pattern on "
        "an i7-9700K. Here the same per-point approach is scipy.optimize.minimize "
        "(SLSQP, analytic gradient, tip held) on a random "
        f"sample of {b['points']} points of the {b['grid']} grid, "
        "extrapolated to the whole grid; both engines compute the whole map in the same run.",
        "",
        "| approach | time for the full map | per point | speed-up |",
        "|---|---|---|---|",
        "| general optimizer per point (extrapolated) | "
        f"{b['extrapolated_s']:.0f} s | {b['per_point_ms']:.2f} ms | 1 |",
    ]
    for e, r in b["engines"].items():
        lines.append(
            f"| {labels[e]} | {r['engine_s']:.3g} s | "
            f"{r['engine_s'] / (1441**2) * 1e9:.3g} ns | **{r['ratio']:.0f}x** |"
        )
    lines.append("")
    for e, r in b["engines"].items():
        lines.append(
            f"{e}: largest energy difference on the sample {r['max_energy_difference']:.2e} "
            f"(dimensionless); the optimizer found a lower energy at "
            f"{r['baseline_lower_count']} and a higher one at {r['baseline_higher_count']} of "
            "the points."
        )
    return SectionResult(lines, b)


def section_accuracy(options: BenchOptions) -> SectionResult:
    """Accuracy against cost: discretizations and map resolutions, both engines."""
    quick = options.quick
    a = bench_accuracy(quick)
    engines = _engines()
    lines = [
        "## Accuracy against cost",
        "",
        "Error of theta_max+ of the calibrated conventional robot against the continuum value "
        f"{a['continuum_deg']:.6f} deg (Richardson extrapolation of the second-order "
        f"discretization at n = {a['continuum_levels'][0]} and {a['continuum_levels'][1]}, "
        f"{a['continuum_time_s']:.1f} s). Both engines give the same theta_max+ (largest "
        f"difference {a['engines_largest_gap_deg']:.1e} deg).",
        "",
        "| discretization | n | theta_max+ (deg) | error (deg) | "
        + " | ".join(f"time per workspace, {e} (ms)" for e in engines)
        + " |",
        "|---|---|---|---|" + "---|" * len(engines),
    ]
    for r in a["rows"]:
        cells = " | ".join(f"{r[f'time_ms_{e}']:.3g}" for e in engines)
        lines.append(
            f"| {r['discretization']} | {r['n']} | {r['theta_max_deg']:.5f} | "
            f"{r['error_deg']:.2e} | {cells} |"
        )
    lines += [
        "",
        "Map resolution against workspace error (theta_max+ read off the map by following its "
        f"valley, against the engine's {a['engine_theta_max_deg']:.5f} deg at n = 10):",
        "",
        "| map step (deg) | "
        + " | ".join(f"map time, {e} (s)" for e in engines)
        + " | theta_max+ from the map (deg) | error (deg) | valley ends at phi (deg) |",
        "|---|" + "---|" * len(engines) + "---|---|---|",
    ]
    for m in a["maps"]:
        cells = " | ".join(f"{m[f'time_s_{e}']:.3g}" for e in engines)
        lines.append(
            f"| {m['step_deg']:g} | {cells} | {m['theta_max_deg']:.4f} | "
            f"{m['error_deg']:.4f} | {m['snap_phi_deg']:.1f} |"
        )
    from amscr_ros.plots import plot_accuracy_cost

    png = plot_accuracy_cost(a["rows"], options.docs_dir / "accuracy_cost.png")
    lines += ["", f"![error against time]({png.name})"]
    return SectionResult(lines, a)
