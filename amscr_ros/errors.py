"""The package's root error class.

Every error this package raises on purpose derives from :class:`AmscrError`; each
subsystem has a small ``errors`` module with its own subclasses. Invalid input is a
:class:`InputError` (also a ``ValueError``) whose message names the culprit and the
allowed range.

Exit codes of every program (``amscr`` and the nodes): :data:`EXIT_OK` 0 success,
:data:`EXIT_INPUT` 2 bad input (one line naming it), :data:`EXIT_FAILURE` 1 a runtime
failure; :func:`exit_status` tells which an exception is.
"""

from __future__ import annotations


class AmscrError(Exception):
    """Root of all errors raised by amscr_ros."""


class InputError(AmscrError, ValueError):
    """An argument, option, or file value is invalid; the message names it."""


EXIT_OK = 0
"""Success (a node: finished, or stopped by SIGINT / SIGTERM)."""
EXIT_FAILURE = 1
"""A runtime failure: something went wrong that the input did not ask for."""
EXIT_INPUT = 2
"""Bad input: an argument, option, parameter or file; one line names it."""

_INPUT_OS_ERRORS: tuple[type[OSError], ...] = (
    FileNotFoundError,
    IsADirectoryError,
    NotADirectoryError,
    PermissionError,
    FileExistsError,
)


def exit_status(err: BaseException, *, input_errors: tuple[type[BaseException], ...] = ()) -> int:
    """The exit status an exception ends a program with: 2 for bad input, else 1.

    Bad input: an :class:`InputError`, a path the user gave that does not exist, is of the
    wrong kind or may not be used (``FileNotFoundError``, ``PermissionError`` ...), and
    the caller's ``input_errors`` (e.g. a damaged bag named on the command line). Any
    other error, an :class:`AmscrError` included, is a runtime failure.
    """
    bad_input: tuple[type[BaseException], ...] = (InputError, *_INPUT_OS_ERRORS, *input_errors)
    return EXIT_INPUT if isinstance(err, bad_input) else EXIT_FAILURE
