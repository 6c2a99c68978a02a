"""``amscr bench``: the benchmarks (tables on stdout, generated blocks in docs/ pages)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from amscr_ros.cli.common import AddCommand, CliError, Handler
from amscr_ros.validation import validate_scalar


def cmd_bench(args: argparse.Namespace) -> dict[str, Any]:
    from amscr_ros.bench import BenchOptions, run_benchmarks

    extra: dict[str, Any] = {}
    if args.soak_s is not None:
        extra["soak_s"] = validate_scalar(
            "--soak-s", args.soak_s, low=5.0, high=86_400.0, unit="s", error=CliError
        )
    options = BenchOptions(
        quick=args.quick,
        baseline_points=args.baseline_points,
        docs_dir=Path(args.docs),
        extra=extra,
    )
    return run_benchmarks(sections=args.only, options=options, echo=not args.json)


def register(add: AddCommand) -> dict[str, Handler]:
    """Add ``bench``; return its handler."""
    from amscr_ros.bench import section_names

    p = add(
        "bench",
        "benchmarks: what accuracy costs in time (tables, and their blocks in docs/ pages)",
        robot=False,
    )
    p.add_argument("--docs", default="docs", metavar="DIR", help="folder of the pages")
    p.add_argument(
        "--quick", action="store_true", help="fewer repetitions and a smaller baseline sample"
    )
    p.add_argument(
        "--baseline-points",
        type=int,
        default=400,
        help="map points solved by the general optimizer",
    )
    p.add_argument(
        "--soak-s",
        type=float,
        metavar="S",
        help="length of the soak section (--only soak), s (default 600)",
    )
    p.add_argument(
        "--only",
        nargs="+",
        metavar="SECTION",
        help="run only these sections: " + ", ".join(section_names()),
    )
    return {"bench": cmd_bench}
