"""Scene files and the registry of simulated-rig effects.

A scene (``config/scenes/<name>.yaml``) names the non-ideal effects the simulated rig
should have, with their parameters::

    name: noisy_camera
    description: Camera sensor noise and blur, ideal coils and robot.
    seed: 7
    effects:
      camera:
        sensor_noise: {sigma: 4.0}
      coils:
        current_noise: {sigma_a: 0.01}

An effect is a frozen dataclass whose fields (all with defaults) are its parameters,
registered under a group (:data:`GROUPS`) and a name with :func:`register_effect`; its
``__post_init__`` validates the parameters and raises :class:`SceneError` naming the
parameter and the allowed range (:func:`check_parameter` does this in one line). Only
the effects a scene names are constructed; the consumers (coil backend, robot plant,
camera renderer) build their pipelines from :meth:`Scene.effects_in`, so an effect that
is not named costs nothing. Missing ``effects`` means the ideal rig.

Registering modules are imported by :func:`load_scene` (:data:`EFFECT_MODULES`), so the
registry is complete whenever a scene is loaded.
"""

from __future__ import annotations

import dataclasses
import importlib
import types
import typing
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from amscr_ros.config_paths import read_config_yaml
from amscr_ros.rig.errors import SceneError
from amscr_ros.validation import range_text, validate_scalar

GROUPS: tuple[str, ...] = ("coils", "robot", "camera")
"""Effect groups: the coil electronics, the robot plant, the camera."""

EFFECT_MODULES: tuple[str, ...] = (
    "amscr_ros.rig.coil_effects",
    "amscr_ros.rig.camera_effects",
    "amscr_ros.rig.plant",
)
"""Modules that register effects; imported by :func:`load_scene`."""

SCENE_KEYS: tuple[str, ...] = ("name", "description", "seed", "effects")
"""Top-level keys of a scene file."""

_REGISTRY: dict[str, dict[str, type]] = {group: {} for group in GROUPS}

T = TypeVar("T", bound=type)


# --------------------------------------------------------------------------- registry
def register_effect(group: str, name: str) -> Callable[[T], T]:
    """Class decorator registering a frozen dataclass as the effect ``group``/``name``.

    Parameters
    ----------
    group : str
        One of :data:`GROUPS`.
    name : str
        The effect's name in scene files (snake_case).

    Returns
    -------
    callable
        The decorator; it returns the class unchanged apart from the class attributes
        ``effect_group`` and ``effect_name``.

    Raises
    ------
    SceneError
        Unknown group, a class that is not a frozen dataclass, a field without a
        default, or a (group, name) registered twice.
    """
    if group not in _REGISTRY:
        raise SceneError(f"unknown effect group {group!r}; known groups: {', '.join(GROUPS)}")
    if not isinstance(name, str) or not name.isidentifier():
        raise SceneError(f"effect name must be a snake_case identifier, got {name!r}")

    def decorator(cls: T) -> T:
        where = f"effect {group}.{name} ({cls.__module__}.{cls.__qualname__})"
        if not dataclasses.is_dataclass(cls) or not cls.__dataclass_params__.frozen:  # type: ignore[attr-defined]
            raise SceneError(f"{where} must be a frozen dataclass (@dataclass(frozen=True))")
        no_default = [
            f.name
            for f in dataclasses.fields(cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        ]
        if no_default:
            raise SceneError(
                f"{where}: every parameter needs a default; missing for {', '.join(no_default)}"
            )
        if name in _REGISTRY[group]:
            old = _REGISTRY[group][name]
            raise SceneError(
                f"{where} is already registered (by {old.__module__}.{old.__qualname__})"
            )
        cls.effect_group = group  # type: ignore[attr-defined]
        cls.effect_name = name  # type: ignore[attr-defined]
        _REGISTRY[group][name] = cls
        return cls

    return decorator


def known_effects(group: str | None = None) -> dict[str, list[str]]:
    """Registered effect names, sorted, per group (only ``group`` if given).

    Only effects whose modules have been imported are listed; :func:`load_scene` imports
    them all (:func:`import_effect_modules` does it on its own).
    """
    if group is not None:
        _check_group(group, where="known_effects")
        return {group: sorted(_REGISTRY[group])}
    return {g: sorted(_REGISTRY[g]) for g in GROUPS}


def effect_class(group: str, name: str) -> type:
    """The dataclass registered as ``group``/``name``.

    Raises :class:`SceneError` listing the known ones.
    """
    _check_group(group, where="effect_class")
    try:
        return _REGISTRY[group][name]
    except KeyError:
        raise SceneError(_unknown_effect_text(group, name)) from None


def effect_parameters(group: str, name: str) -> dict[str, object]:
    """Parameter names of an effect with their default values."""
    cls = effect_class(group, name)
    return {f.name: getattr(cls(), f.name) for f in dataclasses.fields(cls)}


def import_effect_modules() -> None:
    """Import every module of :data:`EFFECT_MODULES` so that the registry is complete."""
    for module in EFFECT_MODULES:
        importlib.import_module(module)


def check_parameter(effect: object, param: str, ok: bool, allowed: str) -> None:
    """Raise :class:`SceneError` naming ``effect``'s parameter ``param`` unless ``ok``.

    For an effect's ``__post_init__``::

        check_parameter(self, "sigma_a", 0.0 <= self.sigma_a < 1.0, "[0, 1) A")
    """
    if not ok:
        group = getattr(effect, "effect_group", "?")
        key = f"{group}.{getattr(effect, 'effect_name', type(effect).__name__)}"
        value = getattr(effect, param, None)
        raise SceneError(
            f"effect {key}: parameter {param}={value!r} out of range; allowed: {allowed}"
        )


def check_number(
    effect: object,
    param: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    unit: str = "",
) -> None:
    """:func:`check_parameter` for a finite number in ``[low, high]`` (open ends optional).

    The number is checked by the shared :func:`amscr_ros.validation.validate_scalar`.
    """
    value = getattr(effect, param)
    try:
        validate_scalar(
            param,
            value,
            low=low,
            high=high,
            low_open=low_open,
            high_open=high_open,
            unit=unit,
            error=SceneError,
        )
    except SceneError:
        allowed = range_text(low, high, low_open, high_open) + (f" {unit}" if unit else "")
        check_parameter(effect, param, False, allowed)


def _check_group(group: str, *, where: str) -> None:
    if group not in _REGISTRY:
        raise SceneError(
            f"{where}: unknown effect group {group!r}; known groups: {', '.join(GROUPS)}"
        )


def _unknown_effect_text(group: str, name: str) -> str:
    known = ", ".join(sorted(_REGISTRY[group])) or "(none registered)"
    return f"unknown {group} effect {name!r}; known {group} effects: {known}"


# ----------------------------------------------------------------------------- scene
def _freeze_effects(
    effects: Mapping[str, Mapping[str, object]],
) -> Mapping[str, Mapping[str, object]]:
    frozen: dict[str, Mapping[str, object]] = {}
    for group, by_name in effects.items():
        _check_group(group, where="Scene")
        checked: dict[str, object] = {}
        for name, effect in by_name.items():
            cls = effect_class(group, name)
            if not isinstance(effect, cls):
                raise SceneError(
                    f"Scene: effect {group}.{name} must be a {cls.__qualname__}, "
                    f"got {type(effect).__qualname__}"
                )
            checked[name] = effect
        if checked:
            frozen[group] = types.MappingProxyType(checked)
    return types.MappingProxyType(frozen)


@dataclass(frozen=True)
class Scene:
    """A loaded scene: which effects the simulated rig has, and its random seed.

    Parameters
    ----------
    name : str
        Scene name (the file stem unless the file says otherwise).
    description : str
        One line for humans.
    seed : int
        Root seed (>= 0) of every random stream of the scene (:meth:`rng`).
    effects : Mapping[str, Mapping[str, object]]
        group -> effect name -> effect instance (registered dataclass). Groups without
        effects are left out. Stored read-only.
    source : pathlib.Path or None
        The file the scene came from (None if built in code).
    """

    name: str = "ideal"
    description: str = "Ideal rig: no coil, robot or camera effects."
    seed: int = 0
    effects: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    source: Path | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise SceneError(f"Scene: name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.description, str):
            raise SceneError(
                f"Scene {self.name}: description must be a string, got {self.description!r}"
            )
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, (int, np.integer))
            or self.seed < 0
        ):
            raise SceneError(
                f"Scene {self.name}: seed must be a whole number >= 0, got {self.seed!r}"
            )
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "effects", _freeze_effects(self.effects))

    @classmethod
    def ideal(cls) -> Scene:
        """The ideal rig: no effects in any group, seed 0."""
        return cls()

    @property
    def is_ideal(self) -> bool:
        """True if the scene has no effect at all."""
        return not self.effects

    def effect(self, group: str, name: str) -> object | None:
        """The effect instance ``group``/``name`` if the scene names it, else None."""
        _check_group(group, where=f"Scene {self.name}")
        return self.effects.get(group, {}).get(name)

    def effects_in(self, group: str) -> Mapping[str, object]:
        """The effects of one group (name -> instance), empty if the scene names none."""
        _check_group(group, where=f"Scene {self.name}")
        return self.effects.get(group, types.MappingProxyType({}))

    def rng(self, stream: str) -> np.random.Generator:
        """A random generator for one consumer, e.g. ``scene.rng("coils.current_noise")``.

        Streams are independent of each other (distinct ``SeedSequence`` spawn keys
        derived from a CRC-32 of the stream name) and reproducible: the same scene seed
        and stream name give the same numbers on every run and machine. Each call
        returns a fresh generator at the start of its stream.
        """
        if not isinstance(stream, str) or not stream:
            raise SceneError(f"Scene.rng: stream must be a non-empty string, got {stream!r}")
        key = zlib.crc32(stream.encode("utf-8"))
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(key,)))


# ---------------------------------------------------------------------- file loading
def _type_name(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def _coerce(value: Any, hint: Any, where: str) -> Any:
    """Check ``value`` (from YAML) against a field's type hint; lists become tuples.

    Supported hints: float, int, bool, str, tuple[X, ...], tuple[X, Y, ...], X | None,
    Literal[...]; anything else is passed through for the effect's own validation.
    """
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is typing.Any or hint is object:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, where)
            except SceneError:
                continue
        raise SceneError(f"{where} must be {_type_name(hint)}, got {value!r}")
    if origin is typing.Literal:
        if value in args:
            return value
        raise SceneError(
            f"{where} must be one of {', '.join(repr(a) for a in args)}, got {value!r}"
        )
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise SceneError(f"{where} must be true or false, got {value!r}")
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise SceneError(f"{where} must be a whole number, got {value!r}")
    if hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            x = float(value)
            if x != x:  # NaN passes every range comparison: never let it through
                raise SceneError(f"{where} must be a number, got nan")
            return x
        raise SceneError(f"{where} must be a number, got {value!r}")
    if hint is str:
        if isinstance(value, str):
            return value
        raise SceneError(f"{where} must be a string, got {value!r}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise SceneError(f"{where} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if args and len(value) != len(args):
            raise SceneError(f"{where} must be a list of {len(args)} values, got {len(value)}")
        if not args:
            return tuple(value)
        return tuple(
            _coerce(v, a, f"{where}[{i}]")
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    return value


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def build_effect(
    group: str, name: str, params: Mapping[str, Any] | None, *, where: str = ""
) -> object:
    """Construct the effect ``group``/``name`` from a mapping of parameters (as in YAML).

    Unknown parameter names, wrong types and out-of-range values raise
    :class:`SceneError`; the message starts with ``where`` (e.g. the file name).
    """
    prefix = f"{where}: " if where else ""
    key = f"effects.{group}.{name}"
    if group not in _REGISTRY:
        raise SceneError(
            f"{prefix}unknown effect group {group!r}; known groups: {', '.join(GROUPS)}"
        )
    if name not in _REGISTRY[group]:
        raise SceneError(f"{prefix}{key}: {_unknown_effect_text(group, name)}")
    cls = _REGISTRY[group][name]
    if params is None:
        params = {}
    if not isinstance(params, Mapping):
        raise SceneError(f"{prefix}{key} must be a mapping of parameters, got {params!r}")
    hints = typing.get_type_hints(cls)
    fields = [f.name for f in dataclasses.fields(cls) if f.init]
    kwargs: dict[str, Any] = {}
    for param, value in params.items():
        if param not in fields:
            raise SceneError(
                f"{prefix}{key}: unknown parameter {param!r}; "
                f"known parameters: {', '.join(fields)}"
            )
        try:
            kwargs[param] = _coerce(value, hints.get(param, typing.Any), f"{key}.{param}")
        except SceneError as err:
            raise SceneError(f"{prefix}{err}") from None
    try:
        return cls(**kwargs)
    except SceneError as err:
        raise SceneError(f"{prefix}{key}: {_one_line(str(err))}") from err
    except (TypeError, ValueError) as err:
        raise SceneError(f"{prefix}{key}: invalid parameters: {_one_line(str(err))}") from err


def scene_from_dict(
    data: Any, *, source: Path | None = None, default_name: str = "scene"
) -> Scene:
    """Build a :class:`Scene` from the parsed YAML mapping (see the module docstring)."""
    where = str(source) if source is not None else "scene"
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise SceneError(
            f"{where}: a scene file must be a mapping with keys {', '.join(SCENE_KEYS)}"
        )
    unknown = [k for k in data if k not in SCENE_KEYS]
    if unknown:
        raise SceneError(
            f"{where}: unknown key {unknown[0]!r}; known keys: {', '.join(SCENE_KEYS)}"
        )
    name = data.get("name", default_name)
    description = data.get("description", "")
    seed = data.get("seed", 0)
    if not isinstance(name, str) or not name:
        raise SceneError(f"{where}: name must be a non-empty string, got {name!r}")
    if not isinstance(description, str):
        raise SceneError(f"{where}: description must be a string, got {description!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SceneError(f"{where}: seed must be a whole number >= 0, got {seed!r}")
    raw_effects = data.get("effects") or {}
    if not isinstance(raw_effects, Mapping):
        raise SceneError(f"{where}: effects must be a mapping group -> effect -> parameters")
    effects: dict[str, dict[str, object]] = {}
    for group, by_name in raw_effects.items():
        if group not in _REGISTRY:
            raise SceneError(
                f"{where}: unknown effect group {group!r}; known groups: {', '.join(GROUPS)}"
            )
        if by_name is None:
            continue
        if not isinstance(by_name, Mapping):
            raise SceneError(f"{where}: effects.{group} must be a mapping effect -> parameters")
        effects[group] = {
            str(ename): build_effect(group, str(ename), params, where=where)
            for ename, params in by_name.items()
        }
    return Scene(name=name, description=description, seed=seed, effects=effects, source=source)


def scene_dirs() -> list[Path]:
    """Default folders searched for scene names: the package's ``config/scenes``."""
    from amscr_ros.config_paths import config_dir

    return [config_dir() / "scenes"]


def load_scene(name_or_path: str | Path, *, search_dirs: list[Path] | None = None) -> Scene:
    """Load a scene by name (``config/scenes/<name>.yaml``) or from a file path.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A scene name (``config/scenes/<name>.yaml``), or a path: anything with a suffix
        or a path separator, or a :class:`~pathlib.Path` (the one rule of
        :func:`amscr_ros.config_paths.resolve_config`).
    search_dirs : list of pathlib.Path, optional
        Folders searched for a name, in order; default :func:`scene_dirs`.

    Returns
    -------
    Scene
        With only the named effects constructed.

    Raises
    ------
    SceneError
        One line naming the file and the culprit: file not found, YAML syntax error,
        unknown key, group, effect (lists the known ones) or parameter (lists the known
        parameters), wrong type or out-of-range value.
    """
    import_effect_modules()
    path, data = read_config_yaml(
        "scenes",
        name_or_path,
        what="scene",
        error=SceneError,
        search_dirs=search_dirs if search_dirs is not None else scene_dirs(),
    )
    return scene_from_dict(data, source=path, default_name=path.stem)
