"""Errors and boundary validation of the physics core.

Helpers in the style of scipy's ``validate_tol``: each checks one argument and raises a
:class:`ModelInputError` whose message names the argument, the value and the allowed
range. Numerical outcomes (no convergence, a snap) are never exceptions: solvers return
result objects.
"""

from __future__ import annotations

from functools import partial
from typing import Any

from amscr_ros.errors import AmscrError, InputError
from amscr_ros.validation import validate_array
from amscr_ros.validation import validate_int as _validate_int
from amscr_ros.validation import validate_scalar as _validate_scalar


class ModelError(AmscrError):
    """Root of the physics core's errors."""


class ModelInputError(ModelError, InputError):
    """An input of the physics core is invalid; the message names it and the allowed range."""


# The generic validators (amscr_ros.validation), raising ModelInputError.
validate_finite = partial(validate_array, error=ModelInputError)
"""Return a value as a finite float array, or raise naming the first bad entry."""
validate_scalar = partial(_validate_scalar, error=ModelInputError)
validate_int = partial(_validate_int, error=ModelInputError)


def validate_choice(name: str, value: str, choices: Any) -> str:
    """Return ``value`` if it is one of ``choices`` (a mapping or a sequence of names)."""
    names = sorted(choices)
    if value not in choices:
        raise ModelInputError(f"unknown {name} {value!r}; known: {', '.join(names)}")
    return value
