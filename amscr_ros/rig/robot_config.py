"""Robots described in config/robots/*.yaml, turned into :class:`amscr_ros.model.Robot`.

::

    name: conventional
    description: Uniformly magnetized robot of the reference study (CMSCR).
    pattern: {name: uniform}            # or {name: linear, tip_deg: 102.4},
                                        # or {name: custom, samples_deg: [...]}
    n: 10
    discretization: paper
    params:                              # physical units; lengths in mm as the keys say
      youngs_modulus_pa: 3.0e+6
      width_mm: 3.0
      thickness_mm: 1.0
      free_length_mm: 25.0
      clamped_length_mm: 5.0
      magnetization_a_per_m: 45479.64768
      field_a_per_m: 30000.0
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from amscr_ros.config_paths import known_configs, read_config_yaml
from amscr_ros.errors import InputError
from amscr_ros.model import Pattern, Robot, RobotParams
from amscr_ros.rig.errors import RobotConfigError

_PARAM_KEYS = {
    "youngs_modulus_pa": ("youngs_modulus_pa", 1.0),
    "width_mm": ("width_m", 1e-3),
    "thickness_mm": ("thickness_m", 1e-3),
    "free_length_mm": ("free_length_m", 1e-3),
    "clamped_length_mm": ("clamped_length_m", 1e-3),
    "magnetization_a_per_m": ("magnetization_a_per_m", 1.0),
    "field_a_per_m": ("field_a_per_m", 1.0),
}


def known_robots() -> list[str]:
    """Names of the robots shipped in config/robots/."""
    return known_configs("robots")


def pattern_from_dict(data: object, where: str) -> Pattern:
    """A :class:`Pattern` from ``{name, tip_deg}`` or ``{name: custom, samples_deg}``."""
    if not isinstance(data, dict):
        raise RobotConfigError(
            f"{where}: pattern must be a mapping like {{name: linear, tip_deg: 90}}"
        )
    bad = set(data) - {"name", "tip_deg", "samples_deg"}
    if bad:
        raise RobotConfigError(
            f"{where}: unknown pattern key(s) {sorted(bad)}; known: name, samples_deg, tip_deg"
        )
    name = data.get("name", "uniform")
    try:
        if name == "custom":
            return Pattern.custom(np.radians(np.asarray(data.get("samples_deg", []), dtype=float)))
        return Pattern(str(name), float(np.radians(float(data.get("tip_deg", 0.0)))))
    except (TypeError, ValueError) as err:
        raise RobotConfigError(f"{where}: {err}") from err


def robot_from_dict(data: object, *, source: str = "<robot>") -> Robot:
    """Validate a parsed YAML mapping into a :class:`Robot`."""
    if not isinstance(data, dict):
        raise RobotConfigError(f"{source}: a robot must be a mapping")
    bad = set(data) - {"name", "description", "pattern", "n", "discretization", "params", "lambda"}
    if bad:
        raise RobotConfigError(
            f"{source}: unknown key(s) {sorted(bad)}; "
            "known: description, discretization, lambda, n, name, params, pattern"
        )
    raw = data.get("params", {}) or {}
    if not isinstance(raw, dict):
        raise RobotConfigError(f"{source}: params must be a mapping")
    bad = set(raw) - set(_PARAM_KEYS)
    if bad:
        raise RobotConfigError(
            f"{source}: unknown params {sorted(bad)}; known: {', '.join(sorted(_PARAM_KEYS))}"
        )
    kwargs = {}
    for key, value in raw.items():
        field_name, scale = _PARAM_KEYS[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RobotConfigError(f"{source}: params.{key} must be a number, got {value!r}")
        kwargs[field_name] = float(value) * scale
    try:
        params = RobotParams(**kwargs)
        if "lambda" in data:
            params = params.with_lambda(float(data["lambda"]))
        return Robot(
            params=params,
            pattern=pattern_from_dict(data.get("pattern", {"name": "uniform"}), source),
            n=data.get("n", 10),
            discretization=str(data.get("discretization", "paper")),
            name=str(data.get("name", Path(source).stem)),
        )
    except InputError as err:
        raise RobotConfigError(f"{source}: {err}") from err


def load_robot(name_or_path: str | Path) -> Robot:
    """``config/robots/<name>.yaml`` or a YAML path, as a :class:`Robot`."""
    path, data = read_config_yaml("robots", name_or_path, what="robot", error=RobotConfigError)
    return robot_from_dict(data, source=str(path))
