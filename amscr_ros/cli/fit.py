"""``amscr fit``: which robot (and which rig errors) explain recorded runs (docs/fit.md)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

from amscr_ros.cli.common import AddCommand, CliError, Handler


def _command_line(args: argparse.Namespace) -> str:
    parts = ["amscr", "fit", *args.bags]
    if args.robot:
        parts += ["--robot", args.robot]
    if args.free:
        parts += ["--free", *args.free]
    if args.set:
        parts += ["--set", *args.set]
    return " ".join(shlex.quote(p) for p in parts)


def cmd_fit(args: argparse.Namespace) -> dict[str, Any]:
    """Fit, write the robot file, the rig suggestion and the plots; print the summary."""
    from amscr_ros.fit import (
        DataOptions,
        FitOptions,
        fit_bags,
        format_summary,
        plot_fit,
        result_json,
        write_rig_suggestion,
        write_robot_file,
    )

    robot = None
    if args.robot:
        from amscr_ros.rig.robot_config import load_robot

        robot = load_robot(args.robot)
    options = FitOptions(
        free=tuple(args.free) if args.free else None,
        fixed=tuple(_setting(item) for item in args.set or ()),
        data=DataOptions(snap_threshold_deg=args.snap_threshold_deg),
        snap_window_deg=args.snap_window_deg,
        snap_window_s=args.snap_window_s,
        bootstrap=args.bootstrap,
        bootstrap_refits=args.bootstrap_refits,
        seed=args.seed,
        n_range=(args.n_range[0], args.n_range[1]),
    )
    from amscr_ros.rig.coils import load_rig_config

    rig = load_rig_config(args.rig_config)  # fail early on a bad file
    result = fit_bags(args.bags, robot=robot, options=options)
    out = Path(args.out) if args.out else Path("out") / "fit" / Path(args.bags[0]).name
    out.mkdir(parents=True, exist_ok=True)
    robot_file = write_robot_file(result, out / "fitted_robot.yaml", command=_command_line(args))
    rig_file = write_rig_suggestion(
        result,
        rig,
        out / "rig_calibration_suggested.yaml",
        source=args.rig_config or "config/rig.yaml",
    )
    plots = [] if args.no_plots else plot_fit(result, out)
    data = result_json(result, robot_file=robot_file, rig_file=rig_file, plots=plots)
    if not args.json:
        print(format_summary(result))
        print(f"  wrote {robot_file} (robot: --robot FILE, or the predictor's robot parameter)")
        if rig_file is not None:
            print(f"  wrote {rig_file} (coil calibration: the rig's, not the robot's)")
        for p in plots:
            print(f"  wrote {p}")
    if not result.success:
        print(f"amscr: warning: fit did not succeed: {result.message}", file=sys.stderr)
    return data


def _setting(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` of --set."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise CliError(f"--set takes NAME=VALUE (display units, deg for angles), got {text!r}")
    try:
        return name.strip(), float(value)
    except ValueError:
        raise CliError(f"--set {name}: the value must be a number, got {value!r}") from None


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def register(add: AddCommand) -> dict[str, Handler]:
    """Add ``fit``; return its handler."""
    from amscr_ros.fit.parameters import DEFAULT_FREE, PARAMETERS

    p = add(
        "fit",
        "estimate the robot (Lambda/M, psi_tip) and the rig's field and camera offsets "
        "from recorded runs, with 95 % intervals",
        robot=False,
    )
    p.add_argument(
        "bags", nargs="+", metavar="BAG", help="bag folders of one robot (fitted jointly)"
    )
    p.add_argument(
        "--free",
        nargs="+",
        metavar="NAME",
        help=f"parameters to estimate, of: {', '.join(PARAMETERS)} "
        f"(default: {' '.join(DEFAULT_FREE)})",
    )
    p.add_argument(
        "--set",
        nargs="+",
        metavar="NAME=VALUE",
        help="hold parameters at values (deg for angles), e.g. field_offset_deg=1.4 known "
        "from a fit of a uniformly magnetized robot on the same rig",
    )
    p.add_argument(
        "--robot",
        metavar="NAME|FILE",
        help="the robot the bags are of (default: the one their metadata or predictions name)",
    )
    p.add_argument("--out", metavar="DIR", help="output folder (default: out/fit/BAGNAME)")
    p.add_argument(
        "--rig-config",
        metavar="FILE",
        help="the rig calibration the runs were recorded with (default: config/rig.yaml)",
    )
    p.add_argument(
        "--bootstrap", type=_positive_int, default=400, metavar="N", help="bootstrap resamples"
    )
    p.add_argument(
        "--bootstrap-refits",
        type=_positive_int,
        default=0,
        metavar="N",
        help="of the resamples, how many are refitted in full (default: one linear step each)",
    )
    p.add_argument("--seed", type=_positive_int, default=0, help="seed of the bootstrap")
    p.add_argument(
        "--snap-threshold-deg",
        type=float,
        default=20.0,
        metavar="DEG",
        help="a jump of the measured tip angle larger than this between frames is a snap",
    )
    p.add_argument(
        "--snap-window-deg",
        type=float,
        default=3.0,
        metavar="DEG",
        help="samples this close in field direction to a snap are not fitted",
    )
    p.add_argument(
        "--snap-window-s",
        type=float,
        default=0.05,
        metavar="S",
        help="samples this close in time to a snap are not fitted (and the swing after it)",
    )
    p.add_argument(
        "--n-range",
        nargs=2,
        type=int,
        default=[2, 60],
        metavar=("LO", "HI"),
        help="candidates of n when it is free",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNGs")

    def handler(args: argparse.Namespace) -> dict[str, Any]:
        for bag in args.bags:
            if not Path(bag).exists():
                raise CliError(f"bag {bag} not found")
        return cmd_fit(args)

    return {"fit": handler}
