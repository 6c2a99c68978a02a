"""Which engine computes: the compiled kernels, or the numpy path beside them.

The physics core has two implementations of its hot loops: pure numpy (the reference, on
every machine) and compiled C kernels (``amscr_ros.model._ckernels``, built from
``_kernels.c`` by the package's set-up: ``make setup`` / ``pip install -e .`` / colcon).
Both compute the same numbers (the tests compare them); the compiled one is 10-100x
faster. Functions that have both take ``engine=`` (see :data:`ENGINES`):

``"c"``
    the compiled kernels (an error if they are not built);
``"numpy"``
    the numpy path;
``None`` (default)
    ``$AMSCR_ENGINE`` if set, else ``"c"`` when the kernels are built, else ``"numpy"``.

When the extension is missing (no compiler at install time) or stale (built from an older
``_kernels.c``: its API number differs), the default falls back to numpy and
:func:`engine_info` says why; nothing else changes. Rebuild with ``make setup`` (or
``pip install -e .``).
"""

from __future__ import annotations

import os
from types import ModuleType
from typing import Any

from amscr_ros.model.errors import ModelInputError, validate_choice

KERNEL_API = 2
"""The API number of ``_kernels.c`` this Python code was written for."""

KERNEL_FUNCTIONS = ("map_rows", "march", "workspaces", "small_sincos")
"""What the Python side calls in the compiled module."""

ENGINES: dict[str, str] = {
    "c": "compiled kernels (C, OpenMP, SIMD)",
    "numpy": "pure numpy (the reference path)",
}
"""The engines by name, with a description."""

ENGINE_ENV = "AMSCR_ENGINE"
"""Environment variable that chooses the default engine (``c`` or ``numpy``)."""


def check_module(module: Any) -> tuple[ModuleType | None, str]:
    """``(module, "built")`` if ``module`` has this code's kernel API, else ``(None, why)``."""
    try:
        api = module.info().get("api")
    except Exception as err:  # noqa: BLE001 - any failure means: do not use it
        return None, f"the compiled kernels do not answer ({type(err).__name__}: {err})"
    missing = [f for f in KERNEL_FUNCTIONS if not hasattr(module, f)]
    if api != KERNEL_API or missing:
        return None, (
            f"the compiled kernels are stale (API {api}, this code needs {KERNEL_API}); "
            "rebuild them with `make setup` (or `pip install -e .`)"
        )
    return module, "built"


def _load() -> tuple[ModuleType | None, str]:
    try:
        from amscr_ros.model import _ckernels  # type: ignore[attr-defined]
    except ImportError as err:
        return None, (
            f"the compiled kernels are not built ({err}); run `make setup` "
            "(or `pip install -e .`) with a C compiler"
        )
    return check_module(_ckernels)


_CK, _STATUS = _load()


def compiled() -> ModuleType | None:
    """The compiled kernel module, or None when it is not available."""
    return _CK


def engine_info() -> dict[str, Any]:
    """What the engines are here: availability, why not, OpenMP, threads, the default."""
    info: dict[str, Any] = {"compiled": _CK is not None, "status": _STATUS}
    if _CK is not None:
        info |= {k: v for k, v in _CK.info().items() if k != "api"}
    try:
        info["default"] = resolve_engine(None)
    except ModelInputError as err:
        info["default"] = f"invalid: {err}"
    return info


def resolve_engine(engine: str | None) -> str:
    """The engine to use for ``engine`` (None: ``$AMSCR_ENGINE``, else the fastest built)."""
    if engine is None:
        env = os.environ.get(ENGINE_ENV, "").strip()
        if env:
            validate_choice(f"engine (${ENGINE_ENV})", env, ENGINES)
            engine = env
        else:
            return "c" if _CK is not None else "numpy"
    validate_choice("engine", engine, ENGINES)
    if engine == "c" and _CK is None:
        raise ModelInputError(f"engine 'c' is not available: {_STATUS}")
    return engine


def default_threads() -> int:
    """Threads of the compiled kernels: ``$AMSCR_THREADS``, else 0 (every core)."""
    raw = os.environ.get("AMSCR_THREADS", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError as err:
        raise ModelInputError(f"$AMSCR_THREADS must be a whole number >= 0, got {raw!r}") from err
    if value < 0:
        raise ModelInputError(f"$AMSCR_THREADS must be a whole number >= 0, got {raw!r}")
    return value
