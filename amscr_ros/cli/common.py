"""What the ``amscr`` command groups share: the robot options, progress, output folders.

A command group is a module of :mod:`amscr_ros.cli` with a ``register(add)`` function;
``add(name, help, robot=True)`` creates a subcommand with ``--json`` (and the robot
options) and ``register`` returns ``{name: handler}``. A handler takes the parsed
arguments and returns the JSON-able result; it prints its human summary itself unless
``args.json``.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from amscr_ros.errors import InputError

Handler = Callable[[argparse.Namespace], dict[str, Any]]
"""A subcommand: parsed arguments -> the JSON-able result."""


class AddCommand(Protocol):
    """``add(name, help_text, robot=True)``: a new subcommand parser (with ``--json``)."""

    def __call__(
        self, name: str, help_text: str, robot: bool = True
    ) -> argparse.ArgumentParser: ...


class CliError(InputError):
    """A command-line option is invalid."""


NUMBER_LIST = re.compile(
    r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(\s*,\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)*,?$"
)
"""A value that starts with '-' but is a number or a list of numbers (``-1e-3``,
``-109.8,20,45``): argparse's own rule only knows ``-12`` and ``-1.5``."""


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors, and negative numbers (lists, exponents) as values."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # argparse reads an argument as an option when it starts with '-' unless it
        # matches this (no option of ours looks like a number)
        self._negative_number_matcher = NUMBER_LIST

    def error(self, message: str) -> None:  # type: ignore[override]
        # main() prints "amscr: error: ..."; name the subcommand, not the program again
        command = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        raise CliError(f"{command}: {message}" if command else message)


# --- robot options -----------------------------------------------------------------


def add_robot_options(p: argparse.ArgumentParser) -> None:
    """The robot options of every engine command (``--robot``, ``--pattern``, ``--n`` ...)."""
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

    from amscr_ros.model import Pattern, Robot, RobotParams
    from amscr_ros.model.robot import MAX_LAMBDA
    from amscr_ros.params import specs_of
    from amscr_ros.rig.robot_config import load_robot
    from amscr_ros.validation import validate_scalar

    robot = load_robot(args.robot) if args.robot else Robot(name="conventional")
    params = robot.params
    physical = {
        "youngs_modulus_pa": (args.youngs_modulus_pa, 1.0, "--youngs-modulus-pa", "Pa"),
        "magnetization_a_per_m": (
            args.magnetization_a_per_m, 1.0, "--magnetization-a-per-m", "A/m"
        ),
        "field_a_per_m": (args.field_a_per_m, 1.0, "--field-a-per-m", "A/m"),
        "free_length_m": (args.free_length_mm, 1e-3, "--free-length-mm", "mm"),
        "width_m": (args.width_mm, 1e-3, "--width-mm", "mm"),
        "thickness_m": (args.thickness_mm, 1e-3, "--thickness-mm", "mm"),
    }  # fmt: skip
    specs = {s.name: s for s in specs_of(RobotParams)}
    changes = {}
    for key, (value, scale, option, unit) in physical.items():
        if value is not None:
            # the option checked in its own unit against the parameter's range
            spec = specs[key]
            scaled = replace(
                spec,
                default=None,
                unit=unit,
                low=None if spec.low is None else spec.low / scale,
                high=None if spec.high is None else spec.high / scale,
            )
            changes[key] = scaled.validate(value, label=option, error=CliError) * scale
    if changes:
        params = replace(params, **changes)
    if args.lam is not None:
        if args.magnetization_a_per_m is not None:
            raise CliError("give either --lambda or --magnetization-a-per-m, not both")
        validate_scalar("--lambda", args.lam, low=0.0, high=MAX_LAMBDA, error=CliError)
        params = params.with_lambda(args.lam)
    pattern = robot.pattern
    if args.samples_deg or args.samples_file:
        if args.pattern not in (None, "custom"):
            raise CliError("--samples-deg/--samples-file go with --pattern custom")
        pattern = Pattern.custom(np.radians(read_samples(args)))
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


def read_samples(args: argparse.Namespace) -> np.ndarray:
    """The custom pattern's samples (deg) from ``--samples-deg`` or ``--samples-file``."""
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


def robot_json(robot: Any) -> dict[str, Any]:
    """The robot as the commands' JSON shows it."""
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


# --- progress and output folders ---------------------------------------------------


def progress_bar(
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


def out_dir(path: str | None, default: str) -> Path:
    """The output folder ``path`` (or ``default``), created; one-line error if it cannot be."""
    out = Path(path or default)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CliError(f"cannot create output folder {str(out)!r}: {err.strerror}") from err
    return out
