"""Bad options of every ``amscr`` subcommand: exit status 2, one line, no traceback.

The cases are generated from the parser itself (every subcommand, every typed option,
every option with choices), so a new option is covered the day it is added. Nothing here
reaches a command's handler: argparse or the finite-number check refuses first. The exit
codes of the other outcomes (1 for a runtime failure, 0 for success) are checked on
:func:`amscr_ros.errors.exit_status`.
"""

from __future__ import annotations

import argparse

import pytest

from amscr_ros.bags import BagReadError, BagWriteError
from amscr_ros.cli import build_parser, main
from amscr_ros.errors import EXIT_FAILURE, EXIT_INPUT, AmscrError, InputError, exit_status


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    parser, _ = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _cases() -> list[tuple[str, list[str], str]]:
    cases: list[tuple[str, list[str], str]] = []
    for name, p in _subcommands().items():
        positionals = [
            "some_file"
            for a in p._actions
            if not a.option_strings and a.nargs not in ("?", "*") and a.dest != "help"
        ]
        required = {
            a.option_strings[-1]: str(sorted(a.choices)[0]) if a.choices else "1"
            for a in p._actions
            if a.required and a.option_strings
        }

        def base(
            skip: str = "", name: str = name, pos: list[str] = positionals, req: dict = required
        ) -> list[str]:
            """The subcommand with what it requires (valid values), but the option tested."""
            out = [name, *pos]
            for opt, value in req.items():
                if opt != skip:
                    out += [opt, value]
            return out

        cases.append((f"{name}-unknown-option", [*base(), "--bogus"], "--bogus"))
        for action in p._actions:
            if not action.option_strings or action.nargs == 0:
                continue
            opt = action.option_strings[-1]
            count = action.nargs if isinstance(action.nargs, int) else 1
            if action.type in (float, int):
                cases.append(
                    (f"{name}{opt}-not-a-number", [*base(opt), opt, *["abc"] * count], opt)
                )
            if action.type is float:
                cases.append((f"{name}{opt}-nan", [*base(opt), opt, *["nan"] * count], opt))
                cases.append((f"{name}{opt}-inf", [*base(opt), opt, *["inf"] * count], opt))
            if action.choices:
                cases.append((f"{name}{opt}-choice", [*base(opt), opt, "no_such_choice"], opt))
    return cases


CASES = _cases()


def test_every_subcommand_is_covered() -> None:
    names = {case[1][0] for case in CASES}  # argv[0]: the subcommand (names may have "-")
    assert names == set(_subcommands())
    assert len(CASES) > 100  # the typed options of the engine commands, times three


@pytest.mark.parametrize(("argv", "culprit"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_option_is_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], culprit: str
) -> None:
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert captured.out == ""
    assert err.count("\n") == 0 and "Traceback" not in err
    assert err.startswith("amscr") and culprit.lstrip("-") in err


def test_exit_status_of_each_kind_of_error() -> None:
    assert exit_status(InputError("x")) == EXIT_INPUT
    assert exit_status(FileNotFoundError(2, "No such file", "x.yaml")) == EXIT_INPUT
    assert exit_status(AmscrError("a node died")) == EXIT_FAILURE
    assert exit_status(BagWriteError("disk full")) == EXIT_FAILURE
    assert exit_status(OSError(28, "No space left on device")) == EXIT_FAILURE
    assert exit_status(RuntimeError("bug")) == EXIT_FAILURE
    assert exit_status(BagReadError("damaged"), input_errors=(BagReadError,)) == EXIT_INPUT


def test_a_runtime_failure_is_exit_1_one_line(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def boom(args: argparse.Namespace) -> dict[str, object]:
        raise RuntimeError("something broke\nover two lines")

    parser, handlers = build_parser()
    monkeypatch.setattr("amscr_ros.cli.build_parser", lambda: (parser, {**handlers, "map": boom}))
    monkeypatch.delenv("AMSCR_DEBUG", raising=False)
    assert main(["map"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "internal error: RuntimeError: something broke over" in err
