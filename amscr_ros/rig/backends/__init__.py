"""Coil hardware backends behind one protocol, by name.

:data:`BACKENDS` maps a name to an implementation; :func:`make_backend` opens one. The
protocol and the status record are in :mod:`amscr_ros.rig.backends.base`; the
implementations:

- ``simulated`` (:mod:`~amscr_ros.rig.backends.simulated`): the simulated rig's
  amplifiers and coils, with the scene's coil effects;
- ``scpi`` (:mod:`~amscr_ros.rig.backends.scpi`): programmable DC supplies over SCPI
  with PyVISA (real instruments, or the simulated ones of pyvisa-sim).

Each implementation has a class attribute ``OPTIONS`` (its own keyword options, which
the coil driver declares as parameters of the same names and ``amscr coils`` as
options) and a ``from_config(config, **options)`` constructor that takes the rig's
calibration and limits from a :class:`~amscr_ros.rig.coils.RigConfig`. docs/hardware.md
says how to add one.
"""

from __future__ import annotations

from typing import Any

from amscr_ros.rig.backends.base import AXES, BackendStatus, CoilBackend
from amscr_ros.rig.backends.scpi import DIALECTS, ScpiCoilBackend, ScpiDialect, ScpiSettings
from amscr_ros.rig.backends.simulated import BackendBuilder, SimulatedCoilBackend
from amscr_ros.rig.errors import BackendError

__all__ = [
    "AXES",
    "BACKENDS",
    "DIALECTS",
    "BackendBuilder",
    "BackendStatus",
    "CoilBackend",
    "ScpiCoilBackend",
    "ScpiDialect",
    "ScpiSettings",
    "SimulatedCoilBackend",
    "backend_class",
    "make_backend",
]

BACKENDS: dict[str, type] = {"simulated": SimulatedCoilBackend, "scpi": ScpiCoilBackend}
"""Backend implementations by name."""


def backend_class(name: str) -> Any:
    """The implementation registered as ``name``.

    Raises
    ------
    BackendError
        Unknown name; the message lists the known ones.
    """
    try:
        return BACKENDS[name]
    except (KeyError, TypeError):
        raise BackendError(
            f"unknown coil backend {name!r}; known backends: {', '.join(sorted(BACKENDS))}"
        ) from None


def make_backend(name: str, *, config: Any = None, **options: Any) -> CoilBackend:
    """Open the backend registered as ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`BACKENDS`.
    config : RigConfig, optional
        Given: the backend's ``from_config(config, **options)`` (calibration and limits
        from the rig config, ``options`` among the class's ``OPTIONS``). Not given: the
        class itself is called with ``options``.
    **options
        Keyword options of the backend.

    Raises
    ------
    BackendError
        Unknown name (the message lists the known ones), an unknown option, or invalid
        settings.
    InstrumentError
        Hardware that cannot be opened.
    """
    cls = backend_class(name)
    if config is None:
        return cls(**options)
    unknown = sorted(set(options) - set(cls.OPTIONS))
    if unknown:
        raise BackendError(
            f"{name} backend: unknown option {unknown[0]!r}; known options: "
            f"{', '.join(cls.OPTIONS) or '(none)'}"
        )
    return cls.from_config(config, **options)
