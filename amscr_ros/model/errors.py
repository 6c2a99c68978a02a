"""Errors and boundary validation of the physics core.

Helpers in the style of scipy's ``validate_tol``: each checks one argument and raises a
:class:`ModelInputError` whose message names the argument, the value and the allowed
range. Numerical outcomes (no convergence, a snap) are never exceptions: solvers return
result objects.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.errors import AmscrError, InputError


class ModelError(AmscrError):
    """Root of the physics core's errors."""


class ModelInputError(ModelError, InputError):
    """An input of the physics core is invalid; the message names it and the allowed range."""


def validate_finite(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Return ``value`` as a float array, or raise if any entry is NaN or infinite."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ModelInputError(f"{name} must be a number or an array of numbers, got {value!r}") from err
    if not np.all(np.isfinite(arr)):
        bad = arr[~np.isfinite(arr)].ravel()[0]
        raise ModelInputError(f"{name} must be finite, got {bad!r}")
    return arr


def validate_scalar(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
    unit: str = "",
) -> float:
    """Return ``value`` as a finite float inside ``[low, high]`` (bounds optional)."""
    if isinstance(value, bool):
        raise ModelInputError(f"{name} must be a number, got {value!r}")
    arr = validate_finite(name, value)
    if arr.ndim != 0:
        raise ModelInputError(f"{name} must be a single number, got an array of shape {arr.shape}")
    x = float(arr)
    unit_txt = f" {unit}" if unit else ""
    lo_ok = low is None or (x >= low if low_inclusive else x > low)
    hi_ok = high is None or (x <= high if high_inclusive else x < high)
    if not (lo_ok and hi_ok):
        lo_txt = "-inf" if low is None else f"{low:g}"
        hi_txt = "inf" if high is None else f"{high:g}"
        lb = "[" if (low_inclusive and low is not None) else "("
        rb = "]" if (high_inclusive and high is not None) else ")"
        raise ModelInputError(f"{name} must be in {lb}{lo_txt}, {hi_txt}{rb}{unit_txt}, got {x:g}{unit_txt}")
    return x


def validate_int(name: str, value: Any, *, low: int, high: int | None = None) -> int:
    """Return ``value`` as an int in ``[low, high]``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise ModelInputError(f"{name} must be a whole number, got {value!r}")
    v = int(value)
    if v < low or (high is not None and v > high):
        hi_txt = "" if high is None else f", {high}"
        rng = f"[{low}{hi_txt}]" if high is not None else f"[{low}, inf)"
        raise ModelInputError(f"{name} must be in {rng}, got {v}")
    return v


def validate_choice(name: str, value: str, choices: Any) -> str:
    """Return ``value`` if it is one of ``choices`` (a mapping or a sequence of names)."""
    names = sorted(choices)
    if value not in choices:
        raise ModelInputError(f"unknown {name} {value!r}; known: {', '.join(names)}")
    return value
