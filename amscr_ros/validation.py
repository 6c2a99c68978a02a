"""Boundary validation shared by every subsystem, in the style of scipy's ``validate_tol``.

Each helper checks one value (:func:`validate_scalar`, :func:`validate_positive` for a
physical quantity that is divided by, :func:`validate_int`, :func:`validate_array`) and
raises ``error`` (an :class:`~amscr_ros.errors.InputError`
subclass chosen by the caller's subsystem) with a one-line message naming the value, what
was given and the allowed range. The subsystems bind their own error class
(``amscr_ros.model.errors``, ``amscr_ros.rig.errors``).
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.errors import InputError


def range_text(
    low: float | None,
    high: float | None,
    low_open: bool = False,
    high_open: bool = False,
    *,
    allow_inf: bool = False,
) -> str:
    """An interval as the messages write it: ``[1, 2000]``, ``(0, inf)``, ``(0, inf]``.

    A missing bound is infinite: open, unless ``allow_inf`` (infinity itself allowed).
    """
    lb = "(" if (low_open or (low is None and not allow_inf)) else "["
    rb = ")" if (high_open or (high is None and not allow_inf)) else "]"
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
    allowed = range_text(low, high, low_open, high_open, allow_inf=allow_inf) + unit_txt
    kind = "a number" if allow_inf else "a finite number"
    in_range = "" if low is None and high is None else f" in {allowed}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (int, float, np.integer, np.floating)
    ):
        raise error(f"{name} must be {'a number' if in_range else kind}{in_range}, got {value!r}")
    x = float(value)
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise error(f"{name} must be {kind}{in_range}, got {x!r}")
    lo_ok = low is None or (x > low if low_open else x >= low)
    hi_ok = high is None or (x < high if high_open else x <= high)
    if not (lo_ok and hi_ok):
        raise error(f"{name} must be in {allowed}, got {x:g}{unit_txt}")
    return x


SMALLEST_NORMAL = sys.float_info.min
"""The smallest positive normal float64 (2.2e-308); below it numbers are subnormal."""


def validate_positive(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    unit: str = "",
    error: type[InputError] = InputError,
) -> float:
    """Return a positive physical quantity, or raise ``error`` naming it.

    For a value that is divided by, or raised to a power (a thickness, a modulus, a
    magnetization): zero, negative, subnormal, infinite and NaN values are refused, and so
    is anything outside the physically meaningful ``[low, high]``.

    Parameters
    ----------
    name : str
        The quantity as the message should name it.
    value : float
        The number (ints accepted; booleans and strings refused).
    low : float, optional
        The smallest meaningful value (inclusive, > 0). Default: the smallest normal
        float, so that only zero, negatives and subnormals are refused; give a real
        bound where a power of the value follows (a thickness cubed underflows long
        before the thickness does).
    high : float, optional
        The largest meaningful value (inclusive).
    unit : str
        Unit appended to the numbers in the message.
    error : type
        The :class:`InputError` subclass to raise.
    """
    if low is not None and not low > 0.0:
        raise ValueError(f"validate_positive: low must be > 0, got {low!r}")
    x = validate_scalar(name, value, low=0.0, high=high, low_open=True, unit=unit, error=error)
    unit_txt = f" {unit}" if unit else ""
    floor = SMALLEST_NORMAL if low is None else max(low, SMALLEST_NORMAL)
    if x < floor:
        if x < SMALLEST_NORMAL:
            raise error(
                f"{name} must be a positive normal number (>= {SMALLEST_NORMAL:.3g}{unit_txt}), "
                f"got {x!r}{unit_txt} (subnormal)"
            )
        allowed = range_text(floor, high) + unit_txt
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
