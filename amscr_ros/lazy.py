"""Public names of a package loaded from their modules on first use (PEP 562).

A subsystem's ``__init__`` lists what it exports and where each name lives, and gets its
module-level ``__getattr__`` and ``__dir__`` from :func:`lazy_exports`, so that
``from amscr_ros.bags import open_bag`` imports only what that name needs (the CLI starts
fast, and ``amscr_ros.nodes`` does not import rclpy until a node is asked for).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping
from typing import Any


def lazy_exports(
    package: str, homes: Mapping[str, str], namespace: dict[str, Any], exported: Iterable[str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    homes : mapping
        Public name -> the submodule (relative to ``package``) that defines it.
    namespace : dict
        The package's ``globals()``: a name, once loaded, is cached there.
    exported : iterable of str
        The package's ``__all__`` (what ``dir()`` lists besides its globals).
    """
    names = tuple(exported)

    def __getattr__(name: str) -> Any:  # noqa: N807 - the PEP 562 hook
        module = homes.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:  # noqa: N807 - the PEP 562 hook
        return sorted(set(namespace) | set(names))

    return __getattr__, __dir__
