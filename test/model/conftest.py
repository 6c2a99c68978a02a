"""Fixtures of the physics-core tests: tolerances, naive references, standard robots.

pytest runs with --import-mode=importlib, so the shared modules of this folder
(tolerances.py, references.py) are loaded here by path and handed to tests as fixtures.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

from amscr_ros.model import Pattern, Robot

HERE = Path(__file__).resolve().parent


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"amscr_test_model_{name}", HERE / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


_TOL = _load("tolerances")
_REF = _load("references")


@pytest.fixture(scope="session")
def tol():  # type: ignore[no-untyped-def]
    """The suite's tolerances (test/model/tolerances.py)."""
    return _TOL.TOL


@pytest.fixture(scope="session")
def ref() -> ModuleType:
    """Naive, independent references (test/model/references.py)."""
    return _REF


@pytest.fixture(scope="session")
def robot() -> Robot:
    """The shipped default robot: uniform, n = 10, paper, calibrated Lambda."""
    return Robot()


@pytest.fixture(scope="session")
def linear90() -> Robot:
    """Default robot with the linear pattern, psi_tip = 90 deg."""
    import numpy as np

    return Robot(pattern=Pattern("linear", float(np.radians(90.0))))
