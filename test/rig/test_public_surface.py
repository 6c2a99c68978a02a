"""The rig's public surface.

Every exported name resolves, the errors share one root, and importing the coil model
does not pull in OpenCV or the energy model.
"""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
from pathlib import Path

import pytest

import amscr_ros.rig as rig
from amscr_ros.errors import AmscrError, InputError

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", rig.__all__)
def test_every_exported_name_resolves(name: str) -> None:
    assert getattr(rig, name) is not None
    assert name in dir(rig)


def test_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        rig.Nope  # noqa: B018


def test_one_error_root() -> None:
    errors = [
        obj
        for name in rig.__all__
        if inspect.isclass(obj := getattr(rig, name)) and issubclass(obj, Exception)
    ]
    assert len(errors) >= 9
    for cls in errors:
        assert issubclass(cls, rig.RigError) and issubclass(cls, AmscrError), cls
    for cls in (rig.ExperimentError, rig.RobotConfigError, rig.SceneError, rig.CoilError):
        assert issubclass(cls, rig.RigInputError) and issubclass(cls, InputError)
    assert not issubclass(rig.DriverError, InputError)  # misuse at run time, not input


def test_coil_model_loads_without_opencv_or_the_energy_model() -> None:
    code = (
        "import sys\n"
        "from amscr_ros.rig import CoilDriver, make_backend\n"
        "CoilDriver(make_backend('simulated')).step(0.0)\n"
        "heavy = ('cv2', 'amscr_ros.model', 'amscr_ros.rig.camera')\n"
        "heavy = [m for m in heavy if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )
    assert done.returncode == 0, done.stderr
