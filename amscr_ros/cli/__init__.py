"""The ``amscr`` command line: the engine, the rig, bags and benchmarks at the terminal.

Every subcommand takes ``--json`` and then prints exactly one JSON object on stdout;
without it, a short human summary. Long runs show progress on stderr. Errors are one
line on stderr, never a traceback; exit status 0 success, 2 bad input, 1 a runtime
failure (:func:`main`).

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
from amscr_ros.errors import EXIT_FAILURE, EXIT_INPUT, EXIT_OK, AmscrError, exit_status
from amscr_ros.validation import validate_scalar

EXIT_ERROR = EXIT_INPUT  # the name earlier versions exported

COMMAND_MODULES: tuple[str, ...] = ("engine", "rig", "coils", "vision", "bags", "fit", "bench")
"""The command groups, in the order ``amscr --help`` lists them (modules of this package)."""


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, Handler]]:
    """The ``amscr`` parser and the handler of each subcommand."""
    summary = __doc__.splitlines()[0].replace("``", "") if __doc__ else None
    parser = Parser(prog="amscr", description=summary)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True

    def add(name: str, help_text: str, robot: bool = True) -> argparse.ArgumentParser:
        # argparse %-formats help strings ("95 %" would break `amscr --help`)
        p = sub.add_parser(name, help=help_text.replace("%", "%%"), description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        if robot:
            add_robot_options(p)
        return p

    handlers: dict[str, Handler] = {}
    for module in COMMAND_MODULES:
        handlers.update(importlib.import_module(f"{__name__}.{module}").register(add))
    return parser, handlers


def _option_names(parser: argparse.ArgumentParser, command: str) -> dict[str, str]:
    """``dest -> --option`` of a subcommand (``lam -> --lambda``), for messages."""
    names: dict[str, str] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            for sub_action in action.choices[command]._actions:
                if sub_action.option_strings:
                    names[sub_action.dest] = sub_action.option_strings[-1]
    return names


def _finite_args(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Every float option finite (the shared :func:`~amscr_ros.validation.validate_scalar`)."""
    names = _option_names(parser, getattr(args, "command", ""))
    for key, value in vars(args).items():
        vals = value if isinstance(value, (list, tuple)) else [value]
        for v in vals:
            if isinstance(v, float):
                name = names.get(key, f"--{key.replace('_', '-')}")
                validate_scalar(name, v, error=CliError)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``amscr`` console script; the exit status.

    0 success; 2 bad input (an option, a file it names, a damaged bag to replay): one
    line on stderr, ``amscr: error: ...``; 1 a runtime failure (a node died, a write
    failed, an unexpected error): one line too, the traceback only with ``AMSCR_DEBUG=1``;
    130 interrupted (Ctrl-C).
    """
    from amscr_ros.bags import BagReadError

    parser, handlers = build_parser()
    try:
        args = parser.parse_args(argv)
        _finite_args(parser, args)
        out = handlers[args.command](args)
        if args.json:
            json.dump(_finite_json(out), sys.stdout, allow_nan=False, default=_json_default)
            sys.stdout.write("\n")
        return EXIT_OK
    except KeyboardInterrupt:
        print("amscr: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # noqa: BLE001 - the promise: one line, never a traceback
        status = exit_status(err, input_errors=(BagReadError,))
        if status == EXIT_FAILURE and os.environ.get("AMSCR_DEBUG"):
            raise
        print(f"amscr: error: {_describe(err)}", file=sys.stderr)
        return status


def _describe(err: BaseException) -> str:
    """One line: our own messages as they are, OS errors as "reason: file", others typed."""
    if isinstance(err, OSError) and not isinstance(err, AmscrError):
        filename = getattr(err, "filename", None)
        text = f"{err.strerror or err}: {filename}" if filename else str(err.strerror or err)
    elif isinstance(err, AmscrError):
        text = str(err)
    else:
        text = (
            f"internal error: {type(err).__name__}: {err} "
            "(set AMSCR_DEBUG=1 for the traceback; please report it)"
        )
    return " ".join(text.split())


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


__all__ = [
    "CliError",
    "EXIT_ERROR",
    "EXIT_FAILURE",
    "EXIT_INPUT",
    "EXIT_OK",
    "build_parser",
    "main",
]

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
