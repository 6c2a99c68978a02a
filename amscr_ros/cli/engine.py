"""Engine commands of ``amscr``: workspace, map, response, design, mold, calibrate."""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from amscr_ros.cli.common import (
    AddCommand,
    CliError,
    Handler,
    out_dir,
    progress_bar,
    robot_from_args,
    robot_json,
)


def engine_name(args: argparse.Namespace) -> str:
    """The engine a command runs on (``--engine``, else the default)."""
    from amscr_ros.model.accel import resolve_engine

    return resolve_engine(args.engine)


def cmd_workspace(args: argparse.Namespace) -> dict[str, Any]:
    from amscr_ros.model import workspace

    robot = robot_from_args(args)
    t0 = time.perf_counter()
    ws = workspace(
        robot,
        phi_limit_rad=np.radians(args.phi_limit_deg),
        step_rad=np.radians(args.step_deg),
        engine=args.engine,
    )
    out = ws.as_dict() | {
        "robot": robot_json(robot),
        "time_ms": 1e3 * (time.perf_counter() - t0),
        "engine": engine_name(args),
    }
    if not args.json:
        d = ws.as_dict()
        print(robot.describe())
        print(f"  tip at phi = 0      : {d['tip_at_zero_deg']:8.3f} deg")
        for side in ("plus", "minus"):
            snap = (
                "no snap within the limit"
                if d[f"snap_{side}_phi_deg"] is None
                else (
                    f"snaps at phi = {d[f'snap_{side}_phi_deg']:.4f} deg "
                    f"with tip {d[f'snap_{side}_tip_deg']:.3f} deg"
                )
            )
            print(
                f"  theta_max{'+' if side == 'plus' else '-'}         : "
                f"{d[f'max_{side}_deg']:8.3f} deg ({snap})"
            )
        print(f"  usable workspace    : +-{d['usable_deg']:.3f} deg")
    return out


def cmd_calibrate(args: argparse.Namespace) -> dict[str, Any]:
    from amscr_ros.model import calibrate

    robot = robot_from_args(args)
    cal = calibrate(robot, np.radians(args.target_deg), engine=args.engine)
    out = {
        "lambda": cal.lam,
        "magnetization_a_per_m": cal.magnetization_a_per_m,
        "target_deg": args.target_deg,
        "achieved_deg": float(np.degrees(cal.achieved_rad)),
        "robot": robot_json(cal.robot),
        "engine": engine_name(args),
    }
    if not args.json:
        print(
            f"Lambda = {cal.lam:.10g}, M = {cal.magnetization_a_per_m:.8g} A/m at |H| = "
            f"{robot.params.field_a_per_m:g} A/m "
            f"(theta_max+ = {np.degrees(cal.achieved_rad):.6f} deg)"
        )
    return out


def _response_inputs(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray | None, str]:
    from amscr_ros.model import sweep_path
    from amscr_ros.rig.experiment import load_experiment

    if args.experiment and args.phi_deg:
        raise CliError("give either --phi-deg or --experiment, not both")
    if args.experiment:
        exp = load_experiment(args.experiment)
        phis, mags = exp.waypoints(args.step_deg)
        return phis, mags, exp.name
    if not args.phi_deg:
        raise CliError("response needs --phi-deg A B C ... or --experiment NAME")
    phis = sweep_path(args.phi_deg, args.step_deg)
    return phis, None, "phi " + " -> ".join(f"{x:g}" for x in args.phi_deg) + " deg"


def cmd_response(args: argparse.Namespace) -> dict[str, Any]:
    from amscr_ros.model import respond

    robot = robot_from_args(args)
    phis, mags, label = _response_inputs(args)
    if mags is None and args.magnitude_a_per_m is not None:
        mags = np.full(phis.size, args.magnitude_a_per_m)
    t0 = time.perf_counter()
    res = respond(robot, phis, mags, engine=args.engine)
    dt = time.perf_counter() - t0
    out: dict[str, Any] = {
        "robot": robot_json(robot),
        "sweep": label,
        "phi_deg": np.degrees(res.phi_rad).tolist(),
        "magnitude_a_per_m": res.magnitude_a_per_m.tolist(),
        "tip_deg": np.degrees(res.tip_rad).tolist(),
        "stable": res.stable.tolist(),
        "branch": res.branch.tolist(),
        "snaps": [s.as_dict() for s in res.snaps],
        "events": [s.as_dict() for s in res.events],
        "time_ms": 1e3 * dt,
        "engine": engine_name(args),
    }
    if args.out:
        from amscr_ros.plots import plot_response

        folder = out_dir(args.out, "out/response")
        data = np.column_stack(
            [np.degrees(res.phi_rad), res.magnitude_a_per_m, np.degrees(res.tip_rad), res.branch]
        )
        np.savetxt(
            folder / "response.csv",
            data,
            delimiter=",",
            header="phi_deg,magnitude_a_per_m,tip_deg,branch",
            comments="",
            fmt="%.9g",
        )
        plot_response(res, folder / "response.png")
        out["files"] = [str(folder / "response.csv"), str(folder / "response.png")]
    if not args.json:
        print(f"{robot.describe()}\n  {label}: {phis.size} waypoints in {1e3 * dt:.1f} ms")
        for s in res.snaps:
            d = s.as_dict()
            print(
                f"  snap at phi = {d['phi_deg']:9.4f} deg: "
                f"tip {d['tip_before_deg']:8.3f} -> {d['tip_after_deg']:8.3f} deg"
            )
        if not res.snaps:
            print("  no snaps")
        for f in out.get("files", []):
            print(f"  wrote {f}")
    return out


def cmd_map(args: argparse.Namespace) -> dict[str, Any]:
    from amscr_ros.model import convexity_limit, energy_map, grid_deg, respond, sweep_path

    robot = robot_from_args(args)
    phis = grid_deg(args.phi_range_deg[0], args.phi_range_deg[1], args.phi_step_deg, "map phi")
    tips = grid_deg(
        args.tip_range_deg[0], args.tip_range_deg[1], args.tip_step_deg, "map tip angle"
    )
    update, close = progress_bar(tips.size, "energy map rows", not args.no_progress)
    t0 = time.perf_counter()
    try:
        emap = energy_map(robot, phis, tips, progress=update, engine=args.engine)
    finally:
        close()
    dt = time.perf_counter() - t0
    lo, hi = args.phi_range_deg
    legs = [0.0, min(hi, 360.0), max(lo, -360.0), 0.0]
    res = respond(robot, sweep_path(legs, 0.5), engine=args.engine)
    mp, mt = emap.minima()
    folder = out_dir(args.out, "out/map")
    # uncompressed unless asked: zlib costs a second for the default map (float64 kept:
    # readers get the energies to the solver's precision)
    save = np.savez_compressed if args.compress else np.savez
    save(
        folder / "energy_map.npz",
        phi_rad=emap.phi_rad,
        tip_rad=emap.tip_rad,
        total=emap.total,
        elastic=emap.elastic,
        magnetic=emap.magnetic,
        inner_stable=emap.inner_stable,
        energy_scale_j=emap.energy_scale_j,
    )
    files = [str(folder / "energy_map.npz")]
    if not args.no_plot:
        from amscr_ros.plots import plot_energy_map

        files.append(str(plot_energy_map(emap, folder / "energy_map.png", response=res)))
    out = {
        "robot": robot_json(robot),
        "shape": [int(tips.size), int(phis.size)],
        "phi_step_deg": args.phi_step_deg,
        "tip_step_deg": args.tip_step_deg,
        "time_s": dt,
        "engine": engine_name(args),
        "inner_minimum_unique": bool(robot.lam < convexity_limit(robot.n)),
        "inner_stable_fraction": float(np.mean(emap.inner_stable)),
        "minima_count": int(mp.size),
        "energy_scale_j": emap.energy_scale_j,
        "snaps": [s.as_dict() for s in res.snaps],
        "files": files,
    }
    if not args.json:
        print(
            f"{robot.describe()}\n  map {tips.size} x {phis.size} in {dt:.2f} s; "
            f"{mp.size} stable minima; snaps of the 0 -> +360 -> -360 -> 0 sweep: "
            + ", ".join(f"{s.as_dict()['phi_deg']:.2f}" for s in res.snaps)
            + " deg"
        )
        for f in files:
            print(f"  wrote {f}")
    return out


def cmd_design(args: argparse.Namespace) -> dict[str, Any]:
    from amscr_ros.model import Pattern, compare_patterns, grid_deg, scan_tip_angle, workspace

    robot = robot_from_args(args)
    pattern = args.pattern or "linear"
    base = robot.with_(pattern=Pattern())
    lo, hi = args.tip_range_deg
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        raise CliError(f"--tip-range-deg must be finite with high > low, got {lo:g} {hi:g}")
    if not (np.isfinite(args.tip_step_deg) and args.tip_step_deg > 0):
        raise CliError(f"--tip-step-deg must be > 0, got {args.tip_step_deg:g}")
    # counted before anything is allocated (at most 100000 values)
    tips = grid_deg(lo, hi, args.tip_step_deg, "psi_tip (--tip-range-deg / --tip-step-deg)")
    t0 = time.perf_counter()
    scan = scan_tip_angle(base, tips, pattern=pattern, engine=args.engine)
    dt = time.perf_counter() - t0
    conv = workspace(base, engine=args.engine)
    comparison = compare_patterns(base, np.radians(args.compare_tip_deg), engine=args.engine)
    plateau = np.degrees(scan.plateau)
    out: dict[str, Any] = {
        "robot": robot_json(base),
        "pattern": pattern,
        "optimal_tip_deg": float(np.degrees(scan.optimal_tip)),
        "optimal_max_minus_deg": float(np.degrees(scan.optimal_max_minus)),
        "plateau_deg": [float(plateau[0]), float(plateau[1])],
        "conventional_max_minus_deg": float(np.degrees(conv.max_minus)),
        "scan": {
            "tip_deg": np.degrees(scan.tips).tolist(),
            "max_minus_deg": np.degrees(scan.workspaces.max_minus).tolist(),
            "max_plus_deg": np.degrees(scan.workspaces.max_plus).tolist(),
        },
        "comparison_tip_deg": args.compare_tip_deg,
        "comparison": {k: v.as_dict() for k, v in comparison.items()},
        "scan_time_s": dt,
        "engine": engine_name(args),
    }
    if not args.no_plot:
        from amscr_ros.plots import plot_design_curve, plot_pattern_comparison

        folder = out_dir(args.out, "out/design")
        out["files"] = [
            str(plot_design_curve(scan, folder / f"design_{pattern}.png", conventional=conv)),
            str(
                plot_pattern_comparison(
                    comparison, args.compare_tip_deg, folder / "pattern_comparison.png"
                )
            ),
        ]
    if args.report:
        from amscr_ros.report import design_report

        out["report"] = str(
            design_report(
                base,
                scan,
                comparison,
                conv,
                out_dir(args.report, "out/report"),
                compare_tip_deg=args.compare_tip_deg,
                progress=not args.no_progress,
            )
        )
    if not args.json:
        print(f"{pattern} pattern, {tips.size} psi_tip values in {dt:.2f} s")
        print(
            f"  optimum psi_tip = {out['optimal_tip_deg']:.1f} deg: "
            f"theta_max- = {out['optimal_max_minus_deg']:.3f} deg "
            f"(conventional {out['conventional_max_minus_deg']:.3f} deg)"
        )
        print(f"  plateau (within 0.1 deg): {plateau[0]:.1f} .. {plateau[1]:.1f} deg")
        print(f"  at psi_tip = {args.compare_tip_deg:g} deg:")
        for k, v in comparison.items():
            d = v.as_dict()
            print(
                f"    {k:12s} theta_max- = {d['max_minus_deg']:8.3f}  "
                f"theta_max+ = {d['max_plus_deg']:8.3f} deg"
            )
        for f in out.get("files", []) + ([out["report"]] if "report" in out else []):
            print(f"  wrote {f}")
    return out


def cmd_mold(args: argparse.Namespace) -> dict[str, Any]:
    from amscr_ros.model import mold

    robot = robot_from_args(args)
    if robot.pattern.name == "uniform":
        raise CliError(
            "mold needs a non-uniform pattern (--pattern NAME --tip-deg DEG); "
            "a uniform sample needs no mold"
        )
    m = mold(robot, span=args.span, points=args.points)
    folder = out_dir(args.out, "out/mold")
    stem = f"mold_{robot.pattern.name}_{np.degrees(robot.pattern.tip_rad):g}deg"
    files = [str(m.write_csv(folder / f"{stem}.csv")), str(m.write_svg(folder / f"{stem}.svg"))]
    if not args.no_plot:
        from amscr_ros.plots import plot_mold

        files.append(str(plot_mold(m, folder / f"{stem}.png", title=robot.pattern.describe())))
    out = {
        "robot": robot_json(robot),
        "span": args.span,
        "length_mm": float(m.arc_length_mm[-1]),
        "end_mm": [float(m.x_mm[-1]), float(m.y_mm[-1])],
        "files": files,
    }
    if not args.json:
        print(
            f"mold groove for {robot.pattern.describe()} ({args.span} span), end at "
            f"({m.x_mm[-1]:.3f}, {m.y_mm[-1]:.3f}) mm"
        )
        for f in files:
            print(f"  wrote {f}")
    return out


ENGINE_CHOICES = ("c", "numpy")
"""The names of amscr_ros.model.accel.ENGINES (written out: building the parser must not
import the model)."""


def _engine_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--engine",
        choices=ENGINE_CHOICES,
        help="compiled kernels (c) or the numpy reference; default: c when built "
        "($AMSCR_ENGINE overrides)",
    )


def register(add: AddCommand) -> dict[str, Handler]:
    """Add the engine's subcommands; return their handlers."""
    p = add("workspace", "extreme tip angles and snaps on the branch that starts at phi = 0")
    _engine_option(p)
    p.add_argument(
        "--phi-limit-deg", type=float, default=720.0, help="sweep each side this far (deg)"
    )
    p.add_argument(
        "--step-deg",
        type=float,
        default=2.0,
        help="sampling step of phi (deg); extremes and folds are solved exactly between samples",
    )

    p = add("map", "reduced energy map E*(phi, theta_n) with stable minima and snaps")
    _engine_option(p)
    p.add_argument("--phi-step-deg", type=float, default=0.5)
    p.add_argument("--tip-step-deg", type=float, default=0.5)
    p.add_argument(
        "--phi-range-deg", type=float, nargs=2, default=(-360.0, 360.0), metavar=("LOW", "HIGH")
    )
    p.add_argument(
        "--tip-range-deg", type=float, nargs=2, default=(-360.0, 360.0), metavar=("LOW", "HIGH")
    )
    p.add_argument("--out", metavar="DIR", help="output folder (default out/map)")
    p.add_argument(
        "--compress", action="store_true", help="write the NPZ compressed (2.5x smaller, slower)"
    )
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--no-progress", action="store_true")

    p = add("response", "quasi-static response to a field sweep, with snaps")
    _engine_option(p)
    p.add_argument(
        "--phi-deg", type=float, nargs="+", metavar="DEG", help="directions visited in order (deg)"
    )
    p.add_argument(
        "--experiment", metavar="NAME|FILE", help="experiment plan: config/experiments/NAME.yaml"
    )
    p.add_argument(
        "--step-deg", type=float, default=0.5, help="direction step between waypoints (deg)"
    )
    p.add_argument(
        "--magnitude-a-per-m", type=float, help="field magnitude (default: the robot's field)"
    )
    p.add_argument("--out", metavar="DIR", help="write response.csv and response.png there")

    p = add("design", "psi_tip scan with its optimum and plateau, pattern comparison, report")
    _engine_option(p)
    p.add_argument(
        "--tip-range-deg", type=float, nargs=2, default=(0.0, 180.0), metavar=("LOW", "HIGH")
    )
    p.add_argument("--tip-step-deg", type=float, default=0.1)
    p.add_argument(
        "--compare-tip-deg", type=float, default=90.0, help="psi_tip of the pattern comparison"
    )
    p.add_argument("--out", metavar="DIR", help="plots folder (default out/design)")
    p.add_argument(
        "--report", metavar="DIR", help="write the design report (Markdown + PNGs) there"
    )
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--no-progress", action="store_true")

    p = add("mold", "fixation-mold groove centreline (CSV) and outline (SVG, mm)")
    p.add_argument(
        "--span",
        choices=("free", "sample"),
        default="free",
        help="pattern over the free length (default) or the whole sample",
    )
    p.add_argument("--points", type=int, default=601)
    p.add_argument("--out", metavar="DIR", help="output folder (default out/mold)")
    p.add_argument("--no-plot", action="store_true")

    p = add("calibrate", "Lambda and M that give a target extreme tip angle theta_max+")
    _engine_option(p)
    p.add_argument("--target-deg", type=float, required=True)

    return {
        "workspace": cmd_workspace,
        "map": cmd_map,
        "response": cmd_response,
        "design": cmd_design,
        "mold": cmd_mold,
        "calibrate": cmd_calibrate,
    }
