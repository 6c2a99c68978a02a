"""Errors of the bag tools (:mod:`amscr_ros.bags`).

Every error names the file (or the topic) and the problem in one line. Errors raised by
rosbags, mcap or the operating system are translated into these classes with
``raise ... from err``, so a caller catches :class:`BagError` and never has to know which
library was underneath (the pattern of rosbags ``rosbag2/errors.py`` and mcap
``exceptions.py``).
"""

from __future__ import annotations

from amscr_ros.errors import AmscrError, InputError


class BagError(AmscrError):
    """Root of the errors raised by :mod:`amscr_ros.bags`."""


class BagInputError(BagError, InputError):
    """A bad argument or option of a bag function (also a ``ValueError``); names the culprit."""


class BagTypeError(BagError):
    """A message type is unknown, or its definition could not be found or parsed."""


class BagWriteError(BagError):
    """A bag could not be created or written (existing folder, unknown topic, I/O error)."""


class BagReadError(BagError):
    """A bag could not be read: missing, not a bag, damaged or truncated."""
