"""Errors of the bring-up (:mod:`amscr_ros.bringup`).

:class:`BringupError` is a runtime failure (a node that does not start, dies or goes
silent; a condition never met): exit status 1. :class:`BringupInputError` is bad input
(a name that would leave its folder, an unknown node): exit status 2.
"""

from __future__ import annotations

from amscr_ros.errors import AmscrError, InputError


class BringupError(AmscrError):
    """The graph could not be brought up or kept running; the message says which node and why."""


class BringupInputError(InputError, BringupError):
    """An argument of the bring-up is invalid (a name, a node); the message names it."""


class WaitTimeout(BringupError):
    """A condition did not hold within its time-out.

    Attributes
    ----------
    what : str
        What was waited for (for the message).
    timeout_s : float
        The time-out, s.
    last_error : BaseException or None
        The exception the condition raised the last time it was evaluated, if any (an
        exception counts as "not yet").
    """

    def __init__(self, what: str, timeout_s: float, last_error: BaseException | None) -> None:
        message = f"timed out after {timeout_s:g} s waiting for {what}"
        if last_error is not None:
            message += f" (last error: {type(last_error).__name__}: {last_error})"
        super().__init__(message)
        self.what = what
        self.timeout_s = timeout_s
        self.last_error = last_error


__all__ = ["BringupError", "BringupInputError", "WaitTimeout"]
