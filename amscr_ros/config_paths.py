"""Where the package's ``config/`` folder is, in a source checkout and in an install.

Everyone who reads a shipped configuration (robots, rig calibration, scenes,
experiments, node parameters) finds it through :func:`config_dir` / :func:`config_path`,
so the lookup order lives in one place:

1. the environment variable ``AMSCR_CONFIG_DIR``, if set (tests, custom rigs);
2. the source tree: ``<repo>/config`` next to the ``amscr_ros`` package folder (a
   checkout, ``pip install -e`` or ``colcon build --symlink-install``);
3. the ament share directory ``share/amscr_ros/config`` of a ROS install (found with
   ``ament_index_python`` if it is importable; it is not rclpy);
4. ``<sys.prefix>/share/amscr_ros/config`` (where setup.py's ``data_files`` land in a
   plain pip install).

This module imports neither rclpy nor anything of the package but its root errors.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from amscr_ros.errors import AmscrError, InputError

PACKAGE = "amscr_ros"
ENV_VAR = "AMSCR_CONFIG_DIR"


class ConfigDirNotFoundError(AmscrError, FileNotFoundError):
    """No ``config/`` folder was found; the message lists the places that were tried."""


def repo_root() -> Path | None:
    """The source checkout's root (the folder holding ``amscr_ros/`` and ``config/``), or None."""
    root = Path(__file__).resolve().parent.parent
    if (root / "config").is_dir() and (root / PACKAGE).is_dir():
        return root
    return None


def _ament_share_config() -> Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(PACKAGE)) / "config"
    except Exception:  # PackageNotFoundError, or a broken AMENT_PREFIX_PATH  # noqa: BLE001
        return None


def _candidates() -> list[Path]:
    found: list[Path] = []
    env = os.environ.get(ENV_VAR)
    if env:
        found.append(Path(env).expanduser())
    root = repo_root()
    if root is not None:
        found.append(root / "config")
    share = _ament_share_config()
    if share is not None:
        found.append(share)
    found.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    return found


def config_dir() -> Path:
    """The package's ``config/`` folder.

    Returns
    -------
    pathlib.Path
        The first existing folder in the lookup order of this module's docstring.

    Raises
    ------
    ConfigDirNotFoundError
        If none exists; the message lists every place tried. An ``AMSCR_CONFIG_DIR``
        that does not exist is an error too (it is never silently skipped).
    """
    env = os.environ.get(ENV_VAR)
    if env and not Path(env).expanduser().is_dir():
        raise ConfigDirNotFoundError(f"{ENV_VAR}={env!r} is not a folder")
    tried = _candidates()
    for path in tried:
        if path.is_dir():
            return path
    raise ConfigDirNotFoundError(
        "no amscr_ros config folder found; tried: " + ", ".join(str(p) for p in tried)
    )


def config_path(*parts: str) -> Path:
    """A path inside :func:`config_dir`, e.g. ``config_path("scenes", "ideal.yaml")``.

    The path is returned whether or not the file exists; callers report a missing file
    with their own error.
    """
    return config_dir().joinpath(*parts)


def known_configs(folder: str) -> list[str]:
    """Names of the YAML files shipped in ``config/<folder>/`` (without ``.yaml``)."""
    return sorted(p.stem for p in (config_dir() / folder).glob("*.yaml"))


def read_config_yaml(
    folder: str, name_or_path: str | Path, *, what: str, error: type[InputError]
) -> tuple[Path, Any]:
    """Find ``config/<folder>/<name>.yaml`` (or take a path with a suffix) and parse it.

    Shared by the robot and experiment loaders. A missing file raises ``error`` listing
    the shipped names; a YAML syntax error raises it naming the file, line and column.
    Returns the path and the parsed data.
    """
    import yaml

    path = Path(name_or_path)
    if not path.suffix:
        path = config_dir() / folder / f"{name_or_path}.yaml"
    if not path.is_file():
        raise error(
            f"{what} {str(name_or_path)!r} not found; known: {', '.join(known_configs(folder))}"
        )
    try:
        return path, yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as err:
        raise error(f"{path}: cannot read the {what} file: {err}") from err
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise error(f"{path}: not valid YAML ({at}{problem})") from err
