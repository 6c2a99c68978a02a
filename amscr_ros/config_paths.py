"""Where the package's ``config/`` folder is, in a source checkout and in an install.

Everyone who reads a shipped configuration (robots, rig calibration, scenes,
experiments, node parameters) finds it through :func:`config_dir` / :func:`config_path`
and reads it with :func:`read_config_yaml` (one name-or-path rule, one YAML error
format), so the lookup order lives in one place:

1. the environment variable ``AMSCR_CONFIG_DIR``, if set (tests, custom rigs);
2. the source tree: ``<repo>/config`` next to the ``amscr_ros`` package folder (a
   checkout, ``pip install -e`` or ``colcon build --symlink-install``);
3. the ament share directory ``share/amscr_ros/config`` of a ROS install (found with
   ``ament_index_python`` if it is importable; it is not rclpy);
4. ``<sys.prefix>/share/amscr_ros/config`` (where setup.py's ``data_files`` land in a
   plain pip install).

Name or path (:func:`is_config_name`): a bare name (no suffix, no path separator) is
``config/<folder>/<name>.yaml``; anything with a suffix or a path separator is a path.
An unknown name is refused listing the known ones; a YAML syntax error names the file,
line and column.

This module imports neither rclpy nor anything of the package but its root errors.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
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


YAML_SUFFIXES: tuple[str, ...] = (".yaml", ".yml")


def known_configs(folder: str, *, search_dirs: Sequence[Path] | None = None) -> list[str]:
    """Names of the YAML files in ``config/<folder>/`` (or ``search_dirs``), without suffix."""
    dirs = _folders(folder, search_dirs)
    return sorted(
        {p.stem for d in dirs if d.is_dir() for s in YAML_SUFFIXES for p in d.glob(f"*{s}")}
    )


def is_config_name(name_or_path: str | Path) -> bool:
    """True for a bare name (no suffix, no path separator), False for a path.

    The one name-or-path rule of every configuration argument (robots, scenes,
    experiments, the rig file): ``conventional`` is a name, ``conventional.yaml``,
    ``./conventional``, ``robots/x`` and every :class:`~pathlib.Path` are paths.
    """
    if isinstance(name_or_path, Path):
        return False
    text = str(name_or_path)
    return not ("/" in text or "\\" in text or Path(text).suffix or text.startswith("~"))


def _folders(folder: str, search_dirs: Sequence[Path] | None) -> list[Path]:
    if search_dirs is not None:
        return [Path(d) for d in search_dirs]
    return [config_dir() / folder if folder else config_dir()]


def resolve_config(
    folder: str,
    name_or_path: str | Path,
    *,
    what: str,
    error: type[Exception] = InputError,
    search_dirs: Sequence[Path] | None = None,
) -> Path:
    """The file a configuration argument names, by the one name-or-path rule.

    Parameters
    ----------
    folder : str
        The folder of the names inside ``config/`` (``"robots"``, ``"scenes"``,
        ``"experiments"``; ``""`` for ``config/`` itself, where ``rig.yaml`` is).
    name_or_path : str or pathlib.Path
        A bare name (no suffix, no path separator) is ``config/<folder>/<name>.yaml``
        (or ``.yml``); anything else (see :func:`is_config_name`) is a path, ``~``
        expanded.
    what : str
        What the file is, for the message ("robot", "scene", ...).
    error : type
        The :class:`~amscr_ros.errors.InputError` subclass to raise.
    search_dirs : sequence of pathlib.Path, optional
        Folders to look names up in instead of ``config/<folder>`` (first match wins).

    Raises
    ------
    error
        ``unknown robot 'x'; known: a, b`` for a name, ``<path>: robot file not found``
        for a path; one line.
    """
    if not is_config_name(name_or_path):
        path = Path(name_or_path).expanduser()
        if not path.is_file():
            raise error(f"{path}: {what} file not found")
        return path
    name = str(name_or_path)
    if not name:
        raise error(f"{what}: give a name or a path")
    for d in _folders(folder, search_dirs):
        for suffix in YAML_SUFFIXES:
            candidate = d / f"{name}{suffix}"
            if candidate.is_file():
                return candidate
    known = ", ".join(known_configs(folder, search_dirs=search_dirs)) or "(none)"
    raise error(f"{what} {name!r} not found; known: {known}")


def load_yaml(path: str | Path, *, what: str, error: type[Exception] = InputError) -> Any:
    """Parse a YAML file; a syntax error names the file, line and column (one line).

    Raises
    ------
    error
        ``<path>: cannot read the <what> file: ...`` or
        ``<path>: YAML syntax error at line L, column C: <problem>``.
    """
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        why = getattr(err, "strerror", None) or _one_line(str(err))
        raise error(f"{path}: cannot read the {what} file: {why}") from err
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err)
        raise error(f"{path}: YAML syntax error{at}: {_one_line(problem)}") from err


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def read_config_yaml(
    folder: str,
    name_or_path: str | Path,
    *,
    what: str,
    error: type[Exception] = InputError,
    search_dirs: Sequence[Path] | None = None,
) -> tuple[Path, Any]:
    """:func:`resolve_config` then :func:`load_yaml`: the path and the parsed data.

    The one loader of configuration files (robots, scenes, experiments, the rig file).
    """
    path = resolve_config(folder, name_or_path, what=what, error=error, search_dirs=search_dirs)
    return path, load_yaml(path, what=what, error=error)
