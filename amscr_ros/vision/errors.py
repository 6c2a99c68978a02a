"""Errors of the vision subsystem.

A frame the tracker cannot use is never an exception (``measure_tip`` returns an invalid
:class:`~amscr_ros.vision.tip.TipResult` with the reason); only invalid configuration
(tracker options, a camera description without the needed fields) raises.
"""

from __future__ import annotations

from amscr_ros.errors import AmscrError, InputError


class VisionError(AmscrError):
    """Root of the vision subsystem's errors."""


class TrackerOptionsError(VisionError, InputError):
    """An invalid tracker option or camera description.

    The message names it and the allowed range.
    """


class CalibrationError(VisionError, InputError):
    """A frame, board image or calibration file that cannot be used; the message says why."""


class SourceError(VisionError, InputError):
    """A frame source (device, video, folder, image) that cannot be opened or read.

    Bad input: a missing file, a video OpenCV cannot decode, an empty folder, a path of
    an unknown kind, a device that cannot be opened; the message names it.
    """


class SourceLost(VisionError):
    """A device or stream that was open and stopped delivering frames (a runtime failure)."""
