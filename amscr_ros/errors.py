"""The package's root error class.

Every error this package raises on purpose derives from :class:`AmscrError`; each
subsystem has a small ``errors`` module with its own subclasses. Invalid input is a
:class:`InputError` (also a ``ValueError``) whose message names the culprit and the
allowed range.
"""

from __future__ import annotations


class AmscrError(Exception):
    """Root of all errors raised by amscr_ros."""


class InputError(AmscrError, ValueError):
    """An argument, option, or file value is invalid; the message names it."""
