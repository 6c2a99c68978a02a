"""The ``amscr`` command line: the engine, the rig, bags and benchmarks at the terminal.

Every subcommand takes ``--json`` and then prints exactly one JSON object on stdout;
without it, a short human summary. Long runs show progress on stderr. Errors are one
line on stderr and exit status 2, never a traceback.

The subcommands live in command-group modules listed in :data:`COMMAND_MODULES`, each
with a ``register(add)`` function (see :mod:`amscr_ros.cli.common`).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from amscr_ros.cli.common import CliError, Handler, Parser, add_robot_options
from amscr_ros.errors import AmscrError

EXIT_OK = 0
EXIT_ERROR = 2
EXIT_INTERNAL = 3

COMMAND_MODULES: tuple[str, ...] = ("engine", "rig", "bags", "fit", "bench")
"""The command groups, in the order ``amscr --help`` lists them (modules of this package)."""


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, Handler]]:
    """The ``amscr`` parser and the handler of each subcommand."""
    parser = Parser(prog="amscr", description=__doc__.splitlines()[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True

    def add(name: str, help_text: str, robot: bool = True) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        if robot:
            add_robot_options(p)
        return p

    handlers: dict[str, Handler] = {}
    for module in COMMAND_MODULES:
        handlers.update(importlib.import_module(f"{__name__}.{module}").register(add))
    return parser, handlers


def _finite_args(args: argparse.Namespace) -> None:
    for key, value in vars(args).items():
        vals = value if isinstance(value, (list, tuple)) else [value]
        for v in vals:
            if isinstance(v, float) and not np.isfinite(v):
                raise CliError(f"--{key.replace('_', '-')} must be finite, got {v}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``amscr`` console script."""
    parser, handlers = build_parser()
    try:
        args = parser.parse_args(argv)
        _finite_args(args)
        out = handlers[args.command](args)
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


__all__ = ["CliError", "EXIT_ERROR", "EXIT_INTERNAL", "EXIT_OK", "build_parser", "main"]

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
