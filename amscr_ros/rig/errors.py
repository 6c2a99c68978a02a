"""Errors and boundary validation of the rig.

Coils, driver, backends, scenes, robots and experiments share one root, :class:`RigError`.

Every message names the culprit (argument, file, parameter), the value and the allowed
range, in one line. Validation helpers in the style of scipy's ``validate_tol`` take the
error class to raise, so the scene loader, the coil kernels and the driver share them.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from amscr_ros import validation as _validation
from amscr_ros.errors import AmscrError, InputError


class RigError(AmscrError):
    """Root of the rig's errors: every error raised on purpose in :mod:`amscr_ros.rig`."""


class RigInputError(RigError, InputError):
    """An input of the rig is invalid; the message names it and the allowed range."""


class CoilError(RigInputError):
    """Invalid coil input: currents, fields, calibration matrix or limits."""


class RigConfigError(RigInputError):
    """Invalid rig configuration file (config/rig.yaml) or value in it."""


class BackendError(RigInputError):
    """Unknown backend name, or a backend called with invalid arguments (e.g. time going back)."""


class SceneError(RigInputError):
    """Invalid scene file or effect parameter; the message names the file and the culprit."""


class RobotConfigError(RigInputError):
    """A robot file (config/robots/*.yaml) is invalid; the message names the file and the key."""


class ExperimentError(RigInputError):
    """An experiment file is invalid; the message names the file, the step and the key."""


class InstrumentError(RigError):
    """An instrument could not be opened or set up (not found, no answer, an error).

    Raised only while a backend opens; once open, a backend latches hardware problems
    as a fault instead of raising (see :mod:`amscr_ros.rig.backends.base`).
    """


class DriverError(RigError):
    """The coil driver was used in a way its state does not allow (e.g. after shutdown)."""


# The generic validators live in amscr_ros.validation; here they raise RigInputError
# unless a caller names another subclass with ``error=``.
validate_array = partial(_validation.validate_array, error=RigInputError)
validate_scalar = partial(_validation.validate_scalar, error=RigInputError)
validate_int = partial(_validation.validate_int, error=RigInputError)


def validate_time(what: str, t: object, *, error: type[InputError] = RigInputError) -> float:
    """``t`` as a float if it is a finite number of seconds (not a bool), else ``error``.

    The rig's clocks are passed in (a driver step, a backend call, a plant update); the
    message names the call: ``"step: time t must be a finite number of seconds, got nan"``.
    """
    if (
        isinstance(t, bool)
        or not isinstance(t, (int, float, np.integer, np.floating))
        or not math.isfinite(t)
    ):
        raise error(f"{what}: time t must be a finite number of seconds, got {t!r}")
    return float(t)
