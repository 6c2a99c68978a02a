"""The ``amscr`` command line: the energy-model engine at the terminal.

Every subcommand takes ``--json`` and then prints exactly one JSON object on stdout;
without it, a short human summary. Long runs show progress on stderr. Errors are one
line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from amscr_ros.errors import AmscrError, InputError

EXIT_OK = 0
EXIT_ERROR = 2
EXIT_INTERNAL = 3


class CliError(InputError):
    """A command-line option is invalid."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise CliError(f"{self.prog}: {message}")


# --- robot options -----------------------------------------------------------------


def _add_robot_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("robot (default: the calibrated conventional robot)")
    g.add_argument(
        "--robot", metavar="NAME|FILE", help="robot file: config/robots/NAME.yaml or a YAML path"
    )
    g.add_argument(
        "--pattern",
        metavar="NAME",
        help="uniform, linear, square, exponential, sinusoidal, custom",
    )
    g.add_argument(
        "--tip-deg", type=float, metavar="DEG", help="tip magnetization angle psi_tip (deg)"
    )
    g.add_argument(
        "--samples-deg", metavar="A,B,...", help="custom pattern: psi at equally spaced s (deg)"
    )
    g.add_argument(
        "--samples-file", metavar="FILE", help="custom pattern: psi samples (deg), one per line"
    )
    g.add_argument("--n", type=int, metavar="N", help="number of segments (default 10)")
    g.add_argument("--discretization", metavar="NAME", help="paper (default) or trapezoid")
    g.add_argument(
        "--lambda", dest="lam", type=float, metavar="VALUE", help="magneto-elastic number Lambda"
    )
    g.add_argument("--youngs-modulus-pa", type=float, metavar="PA")
    g.add_argument("--magnetization-a-per-m", type=float, metavar="A/M")
    g.add_argument(
        "--field-a-per-m", type=float, metavar="A/M", help="working field (default 30000)"
    )
    g.add_argument("--free-length-mm", type=float, metavar="MM")
    g.add_argument("--width-mm", type=float, metavar="MM", help="cross-section out of the plane")
    g.add_argument(
        "--thickness-mm", type=float, metavar="MM", help="cross-section in the bending plane"
    )


def robot_from_args(args: argparse.Namespace) -> Any:
    """The robot the options describe (a :class:`amscr_ros.model.Robot`)."""
    from dataclasses import replace

    from amscr_ros.model import Pattern, Robot
    from amscr_ros.rig.robot_config import load_robot

    robot = load_robot(args.robot) if args.robot else Robot(name="conventional")
    params = robot.params
    physical = {
        "youngs_modulus_pa": (args.youngs_modulus_pa, 1.0),
        "magnetization_a_per_m": (args.magnetization_a_per_m, 1.0),
        "field_a_per_m": (args.field_a_per_m, 1.0),
        "free_length_m": (args.free_length_mm, 1e-3),
        "width_m": (args.width_mm, 1e-3),
        "thickness_m": (args.thickness_mm, 1e-3),
    }
    changes = {k: v * s for k, (v, s) in physical.items() if v is not None}
    if changes:
        params = replace(params, **changes)
    if args.lam is not None:
        if args.magnetization_a_per_m is not None:
            raise CliError("give either --lambda or --magnetization-a-per-m, not both")
        params = params.with_lambda(args.lam)
    pattern = robot.pattern
    if args.samples_deg or args.samples_file:
        if args.pattern not in (None, "custom"):
            raise CliError("--samples-deg/--samples-file go with --pattern custom")
        pattern = Pattern.custom(np.radians(_read_samples(args)))
    elif args.pattern is not None or args.tip_deg is not None:
        name = args.pattern or (pattern.name if pattern.name != "uniform" else "linear")
        if name == "custom":
            raise CliError("--pattern custom needs --samples-deg or --samples-file")
        tip = (
            args.tip_deg
            if args.tip_deg is not None
            else (np.degrees(pattern.tip_rad) if pattern.name == name else 90.0)
        )
        pattern = Pattern(name, float(np.radians(tip)))
    kw: dict[str, Any] = {"params": params, "pattern": pattern}
    if args.n is not None:
        kw["n"] = args.n
    if args.discretization is not None:
        kw["discretization"] = args.discretization
    if pattern is not robot.pattern and not args.robot:
        kw["name"] = pattern.name if pattern.name != "uniform" else "conventional"
    return robot.with_(**kw)


def _read_samples(args: argparse.Namespace) -> np.ndarray:
    try:
        if args.samples_file:
            text = Path(args.samples_file).read_text()
            vals = [float(x) for x in text.replace(",", " ").split()]
        else:
            vals = [float(x) for x in args.samples_deg.split(",") if x.strip()]
    except OSError as err:
        raise CliError(
            f"cannot read --samples-file {args.samples_file!r}: {err.strerror}"
        ) from err
    except ValueError as err:
        raise CliError(f"custom pattern samples must be numbers (deg): {err}") from err
    return np.asarray(vals)


def _robot_json(robot: Any) -> dict[str, Any]:
    p = robot.params
    return {
        "name": robot.name,
        "pattern": robot.pattern.name,
        "tip_deg": float(np.degrees(robot.pattern.tip_rad)),
        "n": robot.n,
        "discretization": robot.discretization,
        "lambda": robot.lam,
        "magnetization_a_per_m": p.magnetization_a_per_m,
        "field_a_per_m": p.field_a_per_m,
    }


# --- progress --------------------------------------------------------------------


def _progress(
    total: int, desc: str, enabled: bool
) -> tuple[Callable[[int], None], Callable[[], None]]:
    """A progress bar on stderr (tqdm) that is updated with absolute counts."""
    if not enabled:
        return (lambda k: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, file=sys.stderr, leave=False, mininterval=0.3)

    def update(k: int) -> None:
        bar.update(k - bar.n)

    return update, bar.close


def _out_dir(path: str | None, default: str) -> Path:
    out = Path(path or default)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CliError(f"cannot create output folder {str(out)!r}: {err.strerror}") from err
    return out


# --- subcommands ---------------------------------------------------------------


def cmd_workspace(args: argparse.Namespace) -> dict[str, Any]:
    from amscr_ros.model import workspace

    robot = robot_from_args(args)
    t0 = time.perf_counter()
    ws = workspace(
        robot, phi_limit_rad=np.radians(args.phi_limit_deg), step_rad=np.radians(args.step_deg)
    )
    out = ws.as_dict() | {"robot": _robot_json(robot), "time_ms": 1e3 * (time.perf_counter() - t0)}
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
    cal = calibrate(robot, np.radians(args.target_deg))
    out = {
        "lambda": cal.lam,
        "magnetization_a_per_m": cal.magnetization_a_per_m,
        "target_deg": args.target_deg,
        "achieved_deg": float(np.degrees(cal.achieved_rad)),
        "robot": _robot_json(cal.robot),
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
    res = respond(robot, phis, mags)
    dt = time.perf_counter() - t0
    out: dict[str, Any] = {
        "robot": _robot_json(robot),
        "sweep": label,
        "phi_deg": np.degrees(res.phi_rad).tolist(),
        "magnitude_a_per_m": res.magnitude_a_per_m.tolist(),
        "tip_deg": np.degrees(res.tip_rad).tolist(),
        "stable": res.stable.tolist(),
        "branch": res.branch.tolist(),
        "snaps": [s.as_dict() for s in res.snaps],
        "events": [s.as_dict() for s in res.events],
        "time_ms": 1e3 * dt,
    }
    if args.out:
        from amscr_ros.plots import plot_response

        folder = _out_dir(args.out, "out/response")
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
    update, close = _progress(tips.size, "energy map rows", not args.no_progress)
    t0 = time.perf_counter()
    try:
        emap = energy_map(robot, phis, tips, progress=update)
    finally:
        close()
    dt = time.perf_counter() - t0
    lo, hi = args.phi_range_deg
    legs = [0.0, min(hi, 360.0), max(lo, -360.0), 0.0]
    res = respond(robot, sweep_path(legs, 0.5))
    mp, mt = emap.minima()
    folder = _out_dir(args.out, "out/map")
    np.savez_compressed(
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
        "robot": _robot_json(robot),
        "shape": [int(tips.size), int(phis.size)],
        "phi_step_deg": args.phi_step_deg,
        "tip_step_deg": args.tip_step_deg,
        "time_s": dt,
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
    from amscr_ros.model import Pattern, compare_patterns, scan_tip_angle, workspace

    robot = robot_from_args(args)
    pattern = args.pattern or "linear"
    base = robot.with_(pattern=Pattern())
    lo, hi = args.tip_range_deg
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        raise CliError(f"--tip-range-deg must be finite with high > low, got {lo:g} {hi:g}")
    if not (np.isfinite(args.tip_step_deg) and args.tip_step_deg > 0):
        raise CliError(f"--tip-step-deg must be > 0, got {args.tip_step_deg:g}")
    tips = np.radians(np.arange(lo, hi + 0.5 * args.tip_step_deg, args.tip_step_deg))
    t0 = time.perf_counter()
    scan = scan_tip_angle(base, tips, pattern=pattern)
    dt = time.perf_counter() - t0
    conv = workspace(base)
    comparison = compare_patterns(base, np.radians(args.compare_tip_deg))
    plateau = np.degrees(scan.plateau)
    out: dict[str, Any] = {
        "robot": _robot_json(base),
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
    }
    if not args.no_plot:
        from amscr_ros.plots import plot_design_curve, plot_pattern_comparison

        folder = _out_dir(args.out, "out/design")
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
                _out_dir(args.report, "out/report"),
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
    folder = _out_dir(args.out, "out/mold")
    stem = f"mold_{robot.pattern.name}_{np.degrees(robot.pattern.tip_rad):g}deg"
    files = [str(m.write_csv(folder / f"{stem}.csv")), str(m.write_svg(folder / f"{stem}.svg"))]
    if not args.no_plot:
        from amscr_ros.plots import plot_mold

        files.append(str(plot_mold(m, folder / f"{stem}.png", title=robot.pattern.describe())))
    out = {
        "robot": _robot_json(robot),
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


def cmd_bench(args: argparse.Namespace) -> dict[str, Any]:
    from amscr_ros.benchmarks import run_benchmarks

    return run_benchmarks(
        out_md=Path(args.out),
        quick=args.quick,
        baseline_points=args.baseline_points,
        echo=not args.json,
        sections=args.only,
    )


COMMANDS: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    "workspace": cmd_workspace,
    "map": cmd_map,
    "response": cmd_response,
    "design": cmd_design,
    "mold": cmd_mold,
    "calibrate": cmd_calibrate,
    "bench": cmd_bench,
}


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="amscr", description=__doc__.splitlines()[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def add(name: str, help_text: str, robot: bool = True) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        if robot:
            _add_robot_options(p)
        return p

    p = add("workspace", "extreme tip angles and snaps on the branch that starts at phi = 0")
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
    p.add_argument("--phi-step-deg", type=float, default=0.5)
    p.add_argument("--tip-step-deg", type=float, default=0.5)
    p.add_argument(
        "--phi-range-deg", type=float, nargs=2, default=(-360.0, 360.0), metavar=("LOW", "HIGH")
    )
    p.add_argument(
        "--tip-range-deg", type=float, nargs=2, default=(-360.0, 360.0), metavar=("LOW", "HIGH")
    )
    p.add_argument("--out", metavar="DIR", help="output folder (default out/map)")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--no-progress", action="store_true")

    p = add("response", "quasi-static response to a field sweep, with snaps")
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
    p.add_argument("--target-deg", type=float, required=True)

    p = add(
        "bench",
        "benchmarks: what accuracy costs in time (tables + docs/benchmarks.md)",
        robot=False,
    )
    p.add_argument("--out", default="docs/benchmarks.md", help="Markdown page to write")
    p.add_argument(
        "--quick", action="store_true", help="fewer repetitions and a smaller baseline sample"
    )
    p.add_argument(
        "--baseline-points",
        type=int,
        default=400,
        help="map points solved by the general optimizer",
    )
    p.add_argument("--only", nargs="+", metavar="SECTION", help="run only these sections")
    _register_extra_commands(sub, add)
    return parser


def _register_extra_commands(sub: Any, add: Callable[..., argparse.ArgumentParser]) -> None:
    """Subcommands of the rig side (bring-up, replay), when their modules exist."""
    try:
        from amscr_ros import cli_rig
    except ImportError:
        return
    cli_rig.register(add, COMMANDS)


def _finite_args(args: argparse.Namespace) -> None:
    for key, value in vars(args).items():
        vals = value if isinstance(value, (list, tuple)) else [value]
        for v in vals:
            if isinstance(v, float) and not np.isfinite(v):
                raise CliError(f"--{key.replace('_', '-')} must be finite, got {v}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``amscr`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        _finite_args(args)
        out = COMMANDS[args.command](args)
        if args.json:
            json.dump(_finite_json(out), sys.stdout, allow_nan=False, default=_json_default)
            sys.stdout.write("\n")
        return EXIT_OK
    except AmscrError as err:
        print(f"amscr: error: {err}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("amscr: interrupted", file=sys.stderr)
        return 130
    except OSError as err:
        print(
            f"amscr: error: {err.strerror or err}: {getattr(err, 'filename', '') or ''}".rstrip(
                ": "
            ),
            file=sys.stderr,
        )
        return EXIT_ERROR
    except Exception as err:  # noqa: BLE001 - the promise: one line, never a traceback
        if os.environ.get("AMSCR_DEBUG"):
            raise
        print(
            f"amscr: internal error: {type(err).__name__}: {err} "
            "(set AMSCR_DEBUG=1 for the traceback; please report it)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


def _finite_json(obj: Any) -> Any:
    """NaN and infinities become null: "no value" (a side that never snaps, say)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _finite_json(obj.tolist())
    if isinstance(obj, np.floating):
        return _finite_json(float(obj))
    return obj


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
