"""Boundary validation shared by every subsystem, in the style of scipy's ``validate_tol``.

Each helper checks one value and raises ``error`` (an :class:`~amscr_ros.errors.InputError`
subclass chosen by the caller's subsystem) with a one-line message naming the value, what
was given and the allowed range. The subsystems bind their own error class
(``amscr_ros.model.errors``, ``amscr_ros.rig.errors``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.errors import InputError


def _range_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    lb = "(" if (low_open or low is None) else "["
    rb = ")" if (high_open or high is None) else "]"
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{lb}{lo}, {hi}{rb}"


def validate_array(
    name: str,
    value: ArrayLike,
    *,
    shape: tuple[int | None, ...] | None = None,
    error: type[InputError] = InputError,
) -> NDArray[np.float64]:
    """Return ``value`` as a finite float64 array, or raise ``error`` naming the first bad entry.

    Parameters
    ----------
    name : str
        What the value is, as the message should say it (with its unit).
    value : array_like
        The numbers.
    shape : tuple of int or None, optional
        Required trailing shape; ``None`` entries match any length. ``(3,)`` accepts
        ``(3,)`` and any ``(..., 3)`` batch.
    error : type
        The :class:`InputError` subclass to raise.
    """
    if isinstance(value, (str, bytes)):
        raise error(f"{name} must be numbers, got {value!r}")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise error(f"{name} must be numbers, got {value!r}") from err
    if shape is not None:
        tail = arr.shape[arr.ndim - len(shape) :] if arr.ndim >= len(shape) else None
        if tail is None or any(
            want is not None and got != want for got, want in zip(tail, shape, strict=True)
        ):
            want_txt = "(..., " + ", ".join("n" if s is None else str(s) for s in shape) + ")"
            raise error(f"{name} must have shape {want_txt}, got shape {arr.shape}")
    finite = np.isfinite(arr)
    if not np.all(finite):
        idx = tuple(int(i) for i in np.argwhere(~finite)[0])
        where = f" at index {idx}" if arr.ndim else ""
        raise error(f"{name} must be finite, got {float(arr[idx])!r}{where}")
    return arr


def validate_scalar(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    allow_inf: bool = False,
    unit: str = "",
    error: type[InputError] = InputError,
) -> float:
    """Return ``value`` as a float in the given range, or raise ``error`` naming it.

    Parameters
    ----------
    name : str
        The parameter as the message should name it.
    value : float
        The number; booleans and strings are rejected, NaN always, infinity unless
        ``allow_inf``.
    low, high : float, optional
        Bounds (inclusive unless ``low_open`` / ``high_open``).
    unit : str
        Unit appended to the numbers in the message.
    error : type
        The :class:`InputError` subclass to raise.
    """
    unit_txt = f" {unit}" if unit else ""
    allowed = _range_text(low, high, low_open, high_open) + unit_txt
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (int, float, np.integer, np.floating)
    ):
        raise error(f"{name} must be a number in {allowed}, got {value!r}")
    x = float(value)
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise error(f"{name} must be a finite number in {allowed}, got {x!r}")
    lo_ok = low is None or (x > low if low_open else x >= low)
    hi_ok = high is None or (x < high if high_open else x <= high)
    if not (lo_ok and hi_ok):
        raise error(f"{name} must be in {allowed}, got {x:g}{unit_txt}")
    return x


def validate_int(
    name: str,
    value: Any,
    *,
    low: int | None = None,
    high: int | None = None,
    error: type[InputError] = InputError,
) -> int:
    """Return ``value`` as an int in ``[low, high]``, or raise ``error`` naming it."""
    allowed = f"[{'-inf' if low is None else low}, {'inf' if high is None else high}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise error(f"{name} must be a whole number in {allowed}, got {value!r}")
    v = int(value)
    if (low is not None and v < low) or (high is not None and v > high):
        raise error(f"{name} must be in {allowed}, got {v}")
    return v
