"""Options of the tip tracker (:func:`amscr_ros.vision.tip.measure_tip`).

One frozen dataclass, validated on construction: a bad value raises
:class:`~amscr_ros.vision.errors.TrackerOptionsError` naming the option and its range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from amscr_ros.vision.errors import TrackerOptionsError

__all__ = ["TrackerOptions"]


def _option_error(name: str, value: object, allowed: str) -> TrackerOptionsError:
    return TrackerOptionsError(f"TrackerOptions.{name}={value!r} out of range; allowed: {allowed}")


def _check_number(
    name: str, value: object, low: float, high: float, *, low_open: bool = False
) -> None:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )
    if ok:
        x = float(value)  # type: ignore[arg-type]
        ok = math.isfinite(x) and (x > low if low_open else x >= low) and x <= high
    if not ok:
        raise _option_error(name, value, f"{'(' if low_open else '['}{low:g}, {high:g}]")


@dataclass(frozen=True)
class TrackerOptions:
    """Tuning of :func:`measure_tip` (the defaults suit the default camera and robot).

    Parameters
    ----------
    step_mm : float
        Marching step of the coarse centreline, mm, in [0.1, 5].
    refine_spacing_mm : float
        Spacing of the refined centreline points, mm, in [0.02, 5].
    fit_window_mm : float
        Length of the tip end over which the tip angle is fitted, mm, in [0.5, 20].
        A shorter window follows fast curvature changes, a longer one averages noise;
        for a robot drawn as a coarse polyline keep it within the last segment.
    chord_mm : float
        Chord length of the first (centreline) estimate of the tip angle, mm, in [0.05, 10].
    expected_length_mm : float or None
        Free length of the robot, mm, in (0, 1000]; a visible centreline that differs by
        more than ``length_tolerance_mm`` is refused (occluded tip). None: no check.
    length_tolerance_mm : float
        Allowed length difference, mm, in (0, 1000].
    min_contrast : float
        Least contrast ``|robot - sheet| / max(robot, sheet)`` of a usable robot at the
        clamp exit, in (0, 1) (it must also stand 5 noise deviations clear).
    polarity : {"auto", "dark", "light"}
        Whether the robot is darker or lighter than the sheet; ``auto`` finds it at the
        clamp exit, in every frame.
    line_filter : float
        Width, in robot widths, below which bright structures of the foreground map are
        removed (grey opening: the lines of graph paper or a cutting mat), in [0, 1);
        0: off.
    max_width_ratio : float
        Widest cross-section accepted, in robot widths, in (1, 5]; wider is ambiguous.
    max_turn_deg : float
        Largest turn of the centreline within one step, deg, in (0, 90].
    tip_cap : {"auto", "round", "flat", "cut"}
        Shape of the free end: round (the end of the centreline is half a width inside
        the outline), flat (cut square), cut (flat or at an angle, by hand), or auto
        (the one the end's outline fits best; see :mod:`amscr_ros.vision.end`).
    distortion : tuple of float or None
        plumb_bob coefficients (k1, k2, p1, p2[, k3]) of the lens (CameraInfo ``d``);
        the centreline is undistorted before it is converted to mm. None: ideal lens.
    """

    step_mm: float = 1.0
    refine_spacing_mm: float = 0.25
    fit_window_mm: float = 4.0
    chord_mm: float = 1.0
    expected_length_mm: float | None = 25.0
    length_tolerance_mm: float = 1.0
    min_contrast: float = 0.05
    polarity: Literal["auto", "dark", "light"] = "auto"
    line_filter: float = 0.0
    max_width_ratio: float = 1.6
    max_turn_deg: float = 40.0
    tip_cap: Literal["auto", "round", "flat", "cut"] = "auto"
    distortion: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        _check_number("step_mm", self.step_mm, 0.1, 5.0)
        _check_number("refine_spacing_mm", self.refine_spacing_mm, 0.02, 5.0)
        _check_number("fit_window_mm", self.fit_window_mm, 0.5, 20.0)
        _check_number("chord_mm", self.chord_mm, 0.05, 10.0)
        if self.expected_length_mm is not None:
            _check_number(
                "expected_length_mm", self.expected_length_mm, 0.0, 1000.0, low_open=True
            )
        _check_number("length_tolerance_mm", self.length_tolerance_mm, 0.0, 1000.0, low_open=True)
        _check_number("min_contrast", self.min_contrast, 0.0, 0.999, low_open=True)
        _check_number("max_width_ratio", self.max_width_ratio, 1.0, 5.0, low_open=True)
        _check_number("max_turn_deg", self.max_turn_deg, 0.0, 90.0, low_open=True)
        if self.polarity not in ("auto", "dark", "light"):
            raise _option_error("polarity", self.polarity, "'auto', 'dark' or 'light'")
        _check_number("line_filter", self.line_filter, 0.0, 0.999)
        if self.tip_cap not in ("auto", "round", "flat", "cut"):
            raise _option_error("tip_cap", self.tip_cap, "'auto', 'round', 'flat' or 'cut'")
        if self.distortion is not None:
            try:
                d = tuple(float(x) for x in self.distortion)
            except (TypeError, ValueError) as err:
                raise _option_error(
                    "distortion", self.distortion, "4 or 5 finite numbers"
                ) from err
            if len(d) not in (4, 5) or not all(math.isfinite(x) for x in d):
                raise _option_error("distortion", self.distortion, "4 or 5 finite numbers")
            object.__setattr__(self, "distortion", d)
