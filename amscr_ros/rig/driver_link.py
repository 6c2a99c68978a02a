"""What the simulated rig knows of the coils: the driver's measured currents, while fresh.

The simulated rig (rig_sim) does not own the coils: the driver's backend does, in another
process. rig_sim applies ``K_true @ I`` with ``I`` the *measured* currents the driver
publishes. :class:`DriverLink` holds them and models what real programmable supplies do
when their driver dies: their I/O watchdog switches the outputs off. Here, currents
older than ``timeout_s`` count as the driver gone and the field is zero until fresh
currents arrive again (not latched: rig_sim sees only messages, and a driver that comes
back publishes what really flows).

Input that no driver could have measured is refused (and the previous field kept):
anything but three finite numbers, or a current beyond ``current_limit_a +
overcurrent_margin_a`` (the driver trips beyond that margin, so a larger value is not a
current but a bad message: one huge finite value once stopped rig_sim's output).

Time ``t`` (s) is passed in, on rig_sim's clock (its simulated time when it publishes
``/clock``); nothing here reads a clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.rig.coils import validate_calibration_matrix
from amscr_ros.rig.errors import validate_scalar, validate_time

FloatArray = NDArray[np.float64]

__all__ = ["DriverLink", "LinkState"]


@dataclass(frozen=True)
class LinkState:
    """The link at one time.

    Attributes
    ----------
    field_a_per_m : ndarray, shape (3,)
        The field the robot sees, A/m (zero without fresh currents).
    present : bool
        Fresh currents arrived within ``timeout_s``.
    gone : bool
        Currents had arrived, and none for ``timeout_s``: the driver is gone, the
        supplies' watchdog has switched the outputs off.
    age_s : float or None
        Time since the last accepted currents, s (None before the first).
    """

    field_a_per_m: FloatArray
    present: bool
    gone: bool
    age_s: float | None


class DriverLink:
    """The driver's measured currents as the simulated rig's field (module docstring).

    Parameters
    ----------
    k_true : array_like, shape (3, 3)
        The rig's true K, (A/m)/A.
    current_limit_a, overcurrent_margin_a : float
        The driver's limit and trip margin, A: currents beyond their sum are refused.
    timeout_s : float
        The supplies' watchdog: currents older than this are the driver gone, s, in
        [0.01, 10].
    """

    def __init__(
        self,
        k_true: ArrayLike,
        *,
        current_limit_a: float,
        overcurrent_margin_a: float,
        timeout_s: float,
    ) -> None:
        self.k_true = validate_calibration_matrix(k_true, name="true coil calibration K_true")
        limit = validate_scalar(
            "current_limit_a", current_limit_a, low=0.0, low_open=True, unit="A"
        )
        margin = validate_scalar("overcurrent_margin_a", overcurrent_margin_a, low=0.0, unit="A")
        self.max_current_a = limit + margin
        self.timeout_s = validate_scalar("timeout_s", timeout_s, low=0.01, high=10.0, unit="s")
        self._currents = np.zeros(3)
        self._field = np.zeros(3)
        self._t: float | None = None
        self.accepted = 0
        self.refused = 0

    def receive(self, measured_a: ArrayLike, t: float) -> str | None:
        """Take the driver's measured currents (A, shape (3,)) at ``t``; why refused, or None."""
        t = validate_time("DriverLink.receive", t)
        try:
            currents = np.asarray(measured_a, dtype=np.float64)
        except (TypeError, ValueError):
            self.refused += 1
            return f"coil currents {measured_a!r} are not numbers"
        if currents.shape != (3,) or not np.all(np.isfinite(currents)):
            self.refused += 1
            return f"coil currents {currents.tolist()} are not 3 finite numbers"
        peak = float(np.max(np.abs(currents)))
        if peak > self.max_current_a:
            self.refused += 1
            return (
                f"coil currents {currents.tolist()} A: {peak:.4g} A is beyond what the driver "
                f"lets flow ({self.max_current_a:g} A, limit + trip margin)"
            )
        self._currents = currents.copy()
        self._field = self.k_true @ currents
        self._t = t if self._t is None else max(self._t, t)
        self.accepted += 1
        return None

    def state(self, t: float) -> LinkState:
        """The field and the driver's presence at ``t``."""
        t = validate_time("DriverLink.state", t)
        if self._t is None:
            return LinkState(np.zeros(3), present=False, gone=False, age_s=None)
        age = max(0.0, t - self._t)
        if age > self.timeout_s:
            return LinkState(np.zeros(3), present=False, gone=True, age_s=age)
        return LinkState(self._field.copy(), present=True, gone=False, age_s=age)

    @property
    def currents_a(self) -> FloatArray:
        """The last accepted currents, A (a copy)."""
        return self._currents.copy()

    def __repr__(self) -> str:
        last = "never" if self._t is None else f"{self._t:.3f} s"
        return f"DriverLink(timeout_s={self.timeout_s:g}, last={last})"
