"""Coil hardware backends behind one protocol, by name.

:data:`BACKENDS` maps a name to an implementation; :func:`make_backend` builds one. The
protocol and the status record are in :mod:`amscr_ros.rig.backends.base`; the shipped
implementation is the simulated rig (:mod:`amscr_ros.rig.backends.simulated`).
"""

from __future__ import annotations

from amscr_ros.rig.backends.base import AXES, BackendStatus, CoilBackend
from amscr_ros.rig.backends.simulated import BackendBuilder, SimulatedCoilBackend
from amscr_ros.rig.errors import BackendError

__all__ = [
    "AXES",
    "BACKENDS",
    "BackendBuilder",
    "BackendStatus",
    "CoilBackend",
    "SimulatedCoilBackend",
    "make_backend",
]

BACKENDS: dict[str, type] = {"simulated": SimulatedCoilBackend}
"""Backend implementations by name."""


def make_backend(name: str, **kwargs: object) -> CoilBackend:
    """Construct the backend registered as ``name`` with keyword options.

    Raises
    ------
    BackendError
        Unknown name; the message lists the known ones.
    """
    try:
        cls = BACKENDS[name]
    except (KeyError, TypeError):
        raise BackendError(
            f"unknown coil backend {name!r}; known backends: {', '.join(sorted(BACKENDS))}"
        ) from None
    return cls(**kwargs)
