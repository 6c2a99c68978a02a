"""Options of the tip tracker (:func:`amscr_ros.vision.tip.measure_tip`).

One frozen dataclass, validated on construction: a bad value raises
:class:`~amscr_ros.vision.errors.TrackerOptionsError` naming the option and its range.
Each range is written once, as the field's :func:`~amscr_ros.params.spec_field`
metadata, which the ``tracker`` node's parameters are declared from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from amscr_ros.params import spec_field, validate_fields
from amscr_ros.vision.errors import TrackerOptionsError

__all__ = ["TrackerOptions"]


def _option_error(name: str, value: object, allowed: str) -> TrackerOptionsError:
    return TrackerOptionsError(f"TrackerOptions.{name}={value!r} out of range; allowed: {allowed}")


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
        Free length of the robot, mm, in [0, 1000]; a visible centreline that differs by
        more than ``length_tolerance_mm`` is refused (occluded tip). None or 0: no check
        (0 is stored as None).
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

    The ranges are written once, as :func:`~amscr_ros.params.spec_field` metadata; the
    ``tracker`` node declares its option parameters from them
    (:func:`amscr_ros.params.specs_of`).
    """

    step_mm: float = spec_field(
        1.0, "marching step along the centreline", unit="mm", low=0.1, high=5.0, read_only=False
    )
    refine_spacing_mm: float = spec_field(
        0.25,
        "spacing of the refined centreline points",
        unit="mm",
        low=0.02,
        high=5.0,
        read_only=False,
    )
    fit_window_mm: float = spec_field(
        6.0,
        "length of the tip end over which the tip angle is fitted",
        unit="mm",
        low=0.5,
        high=20.0,
        read_only=False,
    )
    chord_mm: float = spec_field(
        1.0,
        "chord of the first tip-angle estimate",
        unit="mm",
        low=0.05,
        high=10.0,
        read_only=False,
    )
    expected_length_mm: float | None = spec_field(
        25.0,
        "free length of the robot; a different visible length is refused (0: no check)",
        unit="mm",
        low=0.0,
        high=1000.0,
        optional=True,
        read_only=False,
    )
    length_tolerance_mm: float = spec_field(
        1.0,
        "allowed difference from expected_length_mm",
        unit="mm",
        low=0.0,
        low_open=True,
        high=1000.0,
        read_only=False,
    )
    min_contrast: float = spec_field(
        0.05,
        "least contrast |robot - sheet| / max(robot, sheet) of a usable robot at the clamp exit",
        low=0.0,
        low_open=True,
        high=0.999,
        read_only=False,
    )
    polarity: Literal["auto", "dark", "light"] = spec_field(
        "auto",
        "robot darker (dark) or lighter (light) than the sheet; auto finds it in every frame",
        choices=("auto", "dark", "light"),
        read_only=False,
    )
    line_filter: float = spec_field(
        0.0,
        "width, in robot widths, below which bright lines of the foreground map are removed "
        "(graph paper, cutting mats); 0: off",
        low=0.0,
        high=0.999,
        read_only=False,
    )
    max_width_ratio: float = spec_field(
        1.6,
        "widest cross-section accepted, in robot widths",
        low=1.0,
        low_open=True,
        high=5.0,
        read_only=False,
    )
    max_turn_deg: float = spec_field(
        40.0,
        "largest turn of the centreline within one step",
        unit="deg",
        low=0.0,
        low_open=True,
        high=90.0,
        read_only=False,
    )
    tip_cap: Literal["auto", "round", "flat", "cut"] = spec_field(
        "auto",
        "shape of the free end: round (a cap), flat or cut (square), auto (found per frame)",
        choices=("auto", "round", "flat", "cut"),
        read_only=False,
    )
    distortion: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        validate_fields(self, error=TrackerOptionsError)  # each field's spec_field range
        if self.expected_length_mm == 0.0:
            object.__setattr__(self, "expected_length_mm", None)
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
