"""The tracker: :func:`~amscr_ros.vision.tip.measure_tip` with the state a video has.

:class:`Tracker` is what the tracker node, ``amscr track`` and the benchmark run, so a
frame gives the same measurement live and offline: a camera (a calibration, or any
:class:`~amscr_ros.vision.frame.CameraGeometry`), options, and what one frame tells the
next (the last valid tip angle, the tie-breaker of :mod:`amscr_ros.vision.march`).

With a :class:`~amscr_ros.vision.calibration.CameraCalibration` the robot's free length
and the end's shape seen in the zero-field frame are used unless the options say
otherwise: ``expected_length_mm`` takes the calibration's free length, and
``tip_cap="auto"`` becomes the calibrated end when it is ``flat`` or ``cut`` (a ``round``
one stays ``auto``: each frame fits both).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from amscr_ros.vision.frame import CameraGeometry, check_geometry
from amscr_ros.vision.options import TrackerOptions
from amscr_ros.vision.result import TipResult
from amscr_ros.vision.tip import DEFAULT_STAGES, Stages, measure_tip

__all__ = ["Tracker", "options_for"]


def options_for(camera: Any, options: TrackerOptions) -> TrackerOptions:
    """``options`` completed by what a calibration knows (module docstring)."""
    changes: dict[str, Any] = {}
    free = getattr(camera, "free_length_mm", None)
    if free is not None and options.expected_length_mm is not None:
        changes["expected_length_mm"] = float(free)
    end = getattr(camera, "rod_end", None)
    if end in ("flat", "cut") and options.tip_cap == "auto":
        # a round end seen in the zero-field frame is left to each frame's choice: an
        # oblique cut seen square can pass for round there, and fitted as round in every
        # frame it biased the tip angle by several degrees (round or cut, "auto" fits both)
        changes["tip_cap"] = end
    return dataclasses.replace(options, **changes) if changes else options


class Tracker:
    """Measures frame after frame of one camera.

    Parameters
    ----------
    camera : CameraGeometry
        A :class:`~amscr_ros.vision.calibration.CameraCalibration` or a
        :class:`~amscr_ros.rig.camera.CameraSpec`.
    options : TrackerOptions
        Tuning (completed by the calibration, see :func:`options_for`).
    stages : Stages
        The stage functions of :func:`measure_tip`.

    Raises
    ------
    TrackerOptionsError
        A camera without the fields the tracker reads, or options of the wrong type.
    """

    def __init__(
        self,
        camera: CameraGeometry,
        options: TrackerOptions | None = None,
        *,
        stages: Stages = DEFAULT_STAGES,
    ) -> None:
        check_geometry(camera)
        self.camera = camera
        self.options = options_for(camera, options if options is not None else TrackerOptions())
        self.stages = stages
        self.previous_tip_angle_rad: float | None = None
        self.frames = 0
        self.invalid = 0

    def measure(self, image: object) -> TipResult:
        """Measure one frame (never raises for a bad frame: the result says why)."""
        result = measure_tip(
            image,
            self.camera,
            previous_tip_angle_rad=self.previous_tip_angle_rad,
            options=self.options,
            stages=self.stages,
        )
        self.frames += 1
        if result.valid and math.isfinite(result.tip_angle_rad):
            self.previous_tip_angle_rad = float(result.tip_angle_rad)
        else:
            self.invalid += 1
        return result

    def reset(self) -> None:
        """Forget what earlier frames said (a new experiment, a cut in the video)."""
        self.previous_tip_angle_rad = None
