"""Waiting on a condition with a time-out: the one wait of bring-up, tests and benchmarks.

A condition is a callable returning a value; the wait ends when the value is truthy and
returns it. An exception raised by the condition means "not yet" (a file that is being
written, a message that has not arrived, a service that is not there), never the end of
the wait: the last one is reported if the time-out passes. Nothing here sleeps for a
fixed time to let something happen; it polls the condition.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

from amscr_ros.bringup.errors import BringupError, WaitTimeout

T = TypeVar("T")

POLL_S = 0.005
"""Default time between two evaluations of a condition, s."""


def wait_until(
    condition: Callable[[], T],
    *,
    timeout_s: float,
    what: str = "condition",
    poll_s: float = POLL_S,
    abort: Callable[[], str | None] | None = None,
) -> T:
    """Evaluate ``condition`` until it returns a truthy value; return that value.

    Parameters
    ----------
    condition : callable
        Returns the value waited for; falsy or an exception means "not yet".
    timeout_s : float
        Give up after this long, s (monotonic clock). The condition is evaluated at
        least once, and once more after the deadline, so a condition that holds at the
        deadline is not missed under load.
    what : str
        What is waited for, for the time-out message.
    poll_s : float
        Time between evaluations, s.
    abort : callable, optional
        Evaluated before each poll; a non-empty string ends the wait at once with a
        :class:`BringupError` naming it (for example "the node exited with status 1").
        Exceptions from ``abort`` propagate.

    Raises
    ------
    WaitTimeout
        The condition did not hold within ``timeout_s``; the message names ``what`` and
        the last exception of the condition, if any.
    BringupError
        ``abort`` gave a reason to stop waiting.
    """
    deadline = time.monotonic() + timeout_s
    last_error: BaseException | None = None
    while True:
        expired = time.monotonic() > deadline
        try:
            value = condition()
        except Exception as err:  # noqa: BLE001 - an exception is "not yet"
            last_error = err
        else:
            if value:
                return value
        if abort is not None:
            reason = abort()
            if reason:
                raise BringupError(f"gave up waiting for {what}: {reason}")
        if expired:
            raise WaitTimeout(what, timeout_s, last_error)
        time.sleep(poll_s)


__all__ = ["POLL_S", "wait_until"]
