"""Names given on the command line that become file or folder names.

A bag name, a log folder, a run name: one path component, never a path. ``..``, a
separator, a leading dot or dash, control characters, or a name too long for a file
system are refused with one line naming the option, so nothing is written outside the
folder the name belongs to.
"""

from __future__ import annotations

import re

from amscr_ros.bringup.errors import BringupInputError

MAX_NAME_CHARS = 120
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")


def validate_name(name: str, *, what: str) -> str:
    """``name`` if it is a safe single path component; else :class:`BringupInputError`.

    Allowed: letters, digits and ``. _ + -``, starting with a letter or digit, at most
    ``MAX_NAME_CHARS`` characters. ``what`` names the option in the message (``--name``).
    """
    if not isinstance(name, str) or not name:
        raise BringupInputError(f"{what} must not be empty")
    if len(name) > MAX_NAME_CHARS:
        raise BringupInputError(f"{what} is {len(name)} characters long; at most {MAX_NAME_CHARS}")
    if _NAME.fullmatch(name) is None:
        raise BringupInputError(
            f"{what} {name!r} is not a plain name: use letters, digits and . _ + - "
            "(starting with a letter or digit; no path separators, no '..')"
        )
    return name


__all__ = ["MAX_NAME_CHARS", "validate_name"]
