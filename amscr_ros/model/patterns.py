"""Magnetization patterns psi(s) on the normalized arc length s = l / L in [0, 1].

A pattern is a named shape scaled by the tip magnetization angle ``psi_tip`` (rad). The
registry :data:`PATTERN_SHAPES` maps names to vectorized shape functions f(s) with
f(0) = 0 and f(1) = 1 (``psi(s) = psi_tip * f(s)``); ``uniform`` is identically 0 and
``custom`` takes sampled values. Two exact transforms (model.md) are provided:
``negated`` mirrors the response, ``offset`` shifts it in field direction.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.model.errors import (
    ModelInputError,
    validate_choice,
    validate_finite,
    validate_scalar,
)

ShapeFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]

PATTERN_SHAPES: dict[str, ShapeFn] = {
    "uniform": lambda s: np.zeros_like(s),
    "linear": lambda s: s,
    "square": lambda s: s**2,
    "exponential": lambda s: np.expm1(s) / np.expm1(1.0),
    "sinusoidal": lambda s: np.sin(0.5 * np.pi * s),
}
"""Shape functions f(s) of the named patterns; psi(s) = psi_tip * f(s)."""

PATTERN_NAMES: tuple[str, ...] = (*PATTERN_SHAPES, "custom")


@dataclass(frozen=True)
class Pattern:
    """A magnetization pattern psi(s), s in [0, 1], in rad relative to the local axis.

    Parameters
    ----------
    name : str
        One of :data:`PATTERN_NAMES`.
    tip_rad : float
        Tip magnetization angle psi_tip (rad); ignored by ``uniform``.
    samples_rad : tuple of float, optional
        For ``custom``: psi at equally spaced s in [0, 1] (at least 2 values), linearly
        interpolated.
    scale : float
        Multiplier of the whole pattern (-1 after :meth:`negated`).
    offset_rad : float
        Constant added to psi (rad), see :meth:`offset`.
    """

    name: str = "uniform"
    tip_rad: float = 0.0
    samples_rad: tuple[float, ...] = field(default=())
    scale: float = 1.0
    offset_rad: float = 0.0

    def __post_init__(self) -> None:
        validate_choice("pattern", self.name, PATTERN_NAMES)
        validate_scalar("pattern tip angle (rad)", self.tip_rad, low=-100.0, high=100.0)
        validate_scalar("pattern offset (rad)", self.offset_rad, low=-100.0, high=100.0)
        validate_scalar("pattern scale", self.scale, low=-1e6, high=1e6)
        if self.name == "custom":
            vals = validate_finite("custom pattern samples (rad)", self.samples_rad)
            if vals.ndim != 1 or vals.size < 2:
                raise ModelInputError(
                    "custom pattern samples (rad) must be a list of at least 2 numbers, "
                    f"got {vals.size}"
                )
            object.__setattr__(self, "samples_rad", tuple(float(v) for v in vals))
        elif self.samples_rad:
            raise ModelInputError(f"pattern {self.name!r} takes no samples; use pattern 'custom'")

    @classmethod
    def custom(cls, samples_rad: ArrayLike) -> Pattern:
        """A sampled pattern: psi at equally spaced s in [0, 1] (rad)."""
        return cls("custom", 0.0, tuple(np.asarray(samples_rad, dtype=float).ravel()))

    def __call__(self, s: ArrayLike) -> NDArray[np.float64]:
        """psi(s) in rad for s in [0, 1] (any shape)."""
        s_arr = np.asarray(s, dtype=np.float64)
        if self.name == "custom":
            grid = np.linspace(0.0, 1.0, len(self.samples_rad))
            base = np.interp(s_arr, grid, np.asarray(self.samples_rad))
        else:
            base = self.tip_rad * PATTERN_SHAPES[self.name](s_arr)
        return self.scale * base + self.offset_rad

    def negated(self) -> Pattern:
        """The mirrored pattern -psi: its response is (phi, theta) -> (-phi, -theta)."""
        return Pattern(self.name, self.tip_rad, self.samples_rad, -self.scale, -self.offset_rad)

    def offset(self, c_rad: float) -> Pattern:
        """Psi + c: its response is the original one shifted to phi + c."""
        return Pattern(
            self.name, self.tip_rad, self.samples_rad, self.scale, self.offset_rad + float(c_rad)
        )

    def describe(self) -> str:
        """Short human-readable name, e.g. ``linear 90 deg``."""
        if self.name == "uniform":
            txt = "uniform"
        elif self.name == "custom":
            txt = f"custom ({len(self.samples_rad)} samples)"
        else:
            txt = f"{self.name} {np.degrees(self.tip_rad):g} deg"
        if self.scale != 1.0:
            txt = f"{self.scale:g} x {txt}"
        if self.offset_rad:
            txt += f" + {np.degrees(self.offset_rad):g} deg"
        return txt
