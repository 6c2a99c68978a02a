#!/usr/bin/env python3
"""Regenerate (or, with ``--check``, verify) the physics figures quoted in README.md.

Every number the README states about the engine's results comes from a command of the
repository; this script runs those commands (``amscr calibrate``, ``amscr workspace``,
``amscr design`` with ``--json``, and the continuum reference of ``amscr bench --only
accuracy``), formats the sentences, and writes them between generated-block markers
(the ones ``amscr bench`` uses for its pages), so the README cannot drift from the code.

    .venv/bin/python tools/readme_figures.py           # rewrite the blocks in README.md
    .venv/bin/python tools/readme_figures.py --check   # exit 1 and say which block is stale

test/test_readme.py runs the check in every ``make test``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
TOOL = "tools/readme_figures.py"


def amscr_json(*args: str) -> dict[str, Any]:
    """Run ``amscr ARGS --json`` in this process and return its JSON object."""
    from amscr_ros.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main([*args, "--json"])
    if status != 0:
        raise RuntimeError(f"amscr {' '.join(args)} --json exited with status {status}")
    result: dict[str, Any] = json.loads(out.getvalue())
    return result


def _thousands(x: float) -> str:
    """45480 -> '45 480' (the README's way of writing large numbers)."""
    return f"{x:,.0f}".replace(",", " ")


def _sci(x: float) -> str:
    """5e-05 -> '5e-5'."""
    return f"{x:.0e}".replace("e-0", "e-").replace("e+0", "e+")


def block_physics() -> list[str]:
    """The results on the robot of the reference study: calibration, optimum, comparison."""
    cal = amscr_json("calibrate", "--target-deg", "123")
    ws = amscr_json("workspace")
    design = amscr_json("design", "--no-plot", "--no-progress")
    comp = design["comparison"]
    beyond = abs(design["optimal_max_minus_deg"]) - abs(design["conventional_max_minus_deg"])
    lo, hi = design["plateau_deg"]

    def minus(name: str) -> str:
        return f"{abs(comp[name]['max_minus_deg']):.2f}"

    return [
        f"- Calibration: M = {_thousands(cal['magnetization_a_per_m'])} A/m (Lambda = "
        f"{cal['lambda']:.4f}) gives theta_max = {cal['achieved_deg']:.0f} deg with the",
        "  `paper` discretization, as model.md's table (`amscr calibrate --target-deg 123`). The",
        f"  tip peaks at {ws['max_plus_deg']:.0f} deg at phi = {ws['phi_at_max_plus_deg']:.1f} "
        f"deg and the robot snaps at phi = {ws['snap_plus_phi_deg']:.2f} deg from a",
        f"  tip angle of {ws['snap_plus_tip_deg']:.1f} deg (`amscr workspace`).",
        f"- Linear pattern: the optimum is psi_tip = {design['optimal_tip_deg']:.1f} deg with "
        f"theta_max- = {design['optimal_max_minus_deg']:.2f} deg, {beyond:.1f}",
        "  deg beyond the conventional robot; within 0.1 deg of that optimum lies the plateau",
        f"  psi_tip = {lo:.1f} .. {hi:.1f} deg (`amscr design`).",
        f"- At equal psi_tip = {design['comparison_tip_deg']:g} deg: |theta_max-| = "
        f"{minus('linear')} (linear), {minus('square')} (square), {minus('exponential')}",
        f"  (exponential) and {minus('sinusoidal')} deg (sinusoidal), against "
        f"{minus('uniform')} deg for the uniform robot",
        "  (`amscr design`).",
    ]


def block_accuracy() -> list[str]:
    """What the discretization choice costs in accuracy, and what it means for calibration."""
    import numpy as np

    from amscr_ros.model import Robot
    from amscr_ros.model.continuum import continuum_extreme

    continuum = float(np.degrees(continuum_extreme(Robot(), n_levels=(640, 1280))))
    paper = amscr_json("workspace")["max_plus_deg"]
    trap10 = amscr_json("workspace", "--discretization", "trapezoid")["max_plus_deg"]
    trap640 = amscr_json("workspace", "--discretization", "trapezoid", "--n", "640")[
        "max_plus_deg"
    ]
    cal_paper = amscr_json("calibrate", "--target-deg", "123")
    cal_trap = amscr_json(
        "calibrate", "--target-deg", "123", "--discretization", "trapezoid", "--n", "80"
    )
    more = cal_trap["magnetization_a_per_m"] / cal_paper["magnetization_a_per_m"] - 1.0
    return [
        "- **Accuracy** (`amscr bench --only accuracy`, "
        "[docs/benchmarks.md](docs/benchmarks.md)):",
        "  with the same calibrated M, the reference's `paper` discretization at n = 10 puts",
        f"  theta_max at {paper:.1f} deg, {paper - continuum:.1f} deg above the continuum value "
        f"({continuum:.1f} deg,",
        f"  Richardson-extrapolated); `trapezoid` is within {abs(trap10 - continuum):.2f} deg at "
        "n = 10 for the same cost",
        f"  and within {_sci(abs(trap640 - continuum))} deg at n = 640. The calibration of M is "
        "therefore tied to the",
        "  discretization it was made with: `amscr calibrate --target-deg 123 --discretization",
        f"  trapezoid --n 80` gives the continuum-consistent M = "
        f"{_thousands(cal_trap['magnetization_a_per_m'])} A/m (Lambda =",
        f"  {cal_trap['lambda']:.3f}), {100 * more:.0f} % more than the `paper` calibration.",
    ]


def block_convexity() -> list[str]:
    """The convexity limit of the map's inner problem against the calibrated robot."""
    from amscr_ros.model import Robot, convexity_limit

    robot = Robot()
    return [
        "- **Energy maps** (`model/maps.py`): the inner problem (tip held) is strictly convex for",
        f"  Lambda < 4 n^2 sin^2(pi/2n) ({convexity_limit(robot.n):.2f} at n = {robot.n}; the "
        f"calibrated robot has {robot.lam:.2f}), so each map",
        "  point is *the* inner minimum; above that limit the map reports the minimum reached by",
        "  continuation in the tip angle from the straight robot and flags points whose inner",
        "  Hessian is not positive definite.",
    ]


def block_replay() -> list[str]:
    """The comparison table of the shipped bag, as ``amscr replay`` prints it."""
    import tempfile

    bag = REPO / "bags" / "reference_short_sweep_conventional"
    with tempfile.TemporaryDirectory() as out:
        result = amscr_json("replay", str(bag), "--out", out)
    return [
        "`amscr replay bags/reference_short_sweep_conventional` prints:",
        "",
        "```",
        *str(result["table"]).splitlines(),
        "```",
    ]


BLOCKS: dict[str, Callable[[], list[str]]] = {
    "physics": block_physics,
    "replay": block_replay,
    "accuracy": block_accuracy,
    "convexity": block_convexity,
}
"""README blocks by name: ``<!-- BEGIN generated by `tools/readme_figures.py physics` ... -->``."""


def _pattern(name: str) -> re.Pattern[str]:
    from amscr_ros.bench.common import block_markers

    begin, end = block_markers(f"{TOOL} {name}")
    return re.compile(re.escape(begin) + r"\n(.*?)\n" + re.escape(end), re.DOTALL)


def current_blocks(text: str) -> dict[str, str]:
    """The text of each generated block found in ``text``."""
    found = {}
    for name in BLOCKS:
        m = _pattern(name).search(text)
        if m is not None:
            found[name] = m.group(1)
    return found


def render(names: list[str] | None = None) -> dict[str, str]:
    """Fresh text of the named blocks (default all)."""
    return {name: "\n".join(BLOCKS[name]()) for name in (names or list(BLOCKS))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    parser.add_argument("--readme", type=Path, default=README)
    parser.add_argument("--only", nargs="+", choices=sorted(BLOCKS), help="only these blocks")
    args = parser.parse_args(argv)
    names = args.only or list(BLOCKS)
    text = args.readme.read_text(encoding="utf-8")
    have = current_blocks(text)
    missing = [name for name in names if name not in have]
    if missing:
        print(f"{args.readme}: no generated block for {', '.join(missing)}", file=sys.stderr)
        return 1
    fresh = render(names)
    stale = [name for name in names if fresh[name] != have[name]]
    if args.check:
        if stale:
            print(
                f"{args.readme}: stale figures in block(s) {', '.join(stale)}; run "
                f".venv/bin/python {TOOL} to regenerate them",
                file=sys.stderr,
            )
            return 1
        return 0
    for name in stale:
        text = _pattern(name).sub(lambda m, n=name: m.group(0).replace(m.group(1), fresh[n]), text)
    args.readme.write_text(text, encoding="utf-8")
    print(f"{args.readme}: {len(stale)} block(s) rewritten ({', '.join(stale) or 'none'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
