"""The backend protocol: what the coil driver needs from the amplifiers or supplies.

A backend knows its hardware (or its simulation), never ROS and never the driver's
states. Currents are in A, shape (3,) in the coil order x, y, z; time ``t`` is in s,
monotonic, passed in explicitly (nothing here reads a clock, so tests drive a backend
the same way the driver does).

The contract every backend keeps (the driver relies on it):

- construction opens the hardware with every output off and 0 A set, and refuses
  settings that could let more than the driver's limit flow (``current_limit_a``);
- only :meth:`CoilBackend.set_output` switches the outputs on; the driver does it on
  ``enable()`` and switches them off after the safe ramp, on an e-stop and on any trip;
- :meth:`CoilBackend.command` and :meth:`CoilBackend.set_output` raise only for
  programming errors (a wrong shape, a closed backend). A hardware problem (an
  instrument error, a time-out, a lost connection, the supply's own watchdog) is never
  raised: the backend switches every output it can reach off, latches the problem and
  reports it in :attr:`BackendStatus.fault` until it is closed and opened again (the
  driver then latches its e-stop);
- :meth:`CoilBackend.close` leaves every output off at 0 A and is safe to call twice.

Optionally a backend has ``measurement_lag_s`` (float, s): how far its measured currents
can trail a command beyond the coils' own response (a read-back polled every so often);
the driver adds it to the settling allowance of its check of measured against commanded
current. The driver limits what it commands before a backend sees it. To add a backend,
see docs/hardware.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
AXES: tuple[str, str, str] = ("x", "y", "z")
"""Coil axes in the order of every current vector."""


@dataclass(frozen=True)
class BackendStatus:
    """Health of the amplifiers and coils at one time.

    Attributes
    ----------
    temperature_c : float or None
        Hottest coil temperature, deg C (None: not measured by this backend).
    power_w : float or None
        Electrical power dissipated in the coils, sum of R I^2, W (None: not measured).
    fault : str or None
        A hardware fault in one line (a thermal trip, an instrument error, a time-out, a
        lost connection, the supply's watchdog), None if healthy.
    output_on : bool or None
        Whether the outputs are switched on (None: this backend cannot tell).
    """

    temperature_c: float | None = None
    power_w: float | None = None
    fault: str | None = None
    output_on: bool | None = None

    @property
    def ok(self) -> bool:
        """True if the backend reports no fault."""
        return self.fault is None


@runtime_checkable
class CoilBackend(Protocol):
    """What the coil driver needs from the hardware (or its simulation)."""

    name: str
    """Registry name of the implementation (``"simulated"``, ``"scpi"``)."""

    def command(self, currents_a: ArrayLike, t: float) -> None:
        """Command coil currents (A, shape (3,)) at time ``t`` (s, monotonic)."""

    def set_output(self, on: bool, t: float) -> None:
        """Switch every output on or off at time ``t`` (off: 0 A flows)."""

    def measured_currents(self, t: float) -> FloatArray:
        """Measured coil currents at time ``t`` (A, shape (3,))."""

    def status(self, t: float) -> BackendStatus:
        """Temperatures, power and fault at time ``t``."""

    def describe(self) -> str:
        """One line naming the hardware (logs, diagnostics' ``hardware_id``)."""

    def close(self) -> None:
        """Switch the outputs off at 0 A and release the hardware; safe to call twice."""
