"""Errors of the fit (:mod:`amscr_ros.fit`).

Bad input (a bag without tip measurements, a bag of another robot, an unknown parameter
name) is a :class:`FitInputError`, a one-line message naming the bag or the option and
what is allowed; the command line turns it into exit status 2. A fit that runs but
cannot produce an answer is not an exception: :class:`~amscr_ros.fit.estimate.FitResult`
says so in its ``status`` and ``message``.
"""

from __future__ import annotations

from amscr_ros.errors import AmscrError, InputError


class FitError(AmscrError):
    """Root of the errors raised by :mod:`amscr_ros.fit`."""


class FitInputError(FitError, InputError):
    """An input of the fit is invalid; the message names it and what is allowed."""


__all__ = ["FitError", "FitInputError"]
