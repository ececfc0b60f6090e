"""Controller presets: ``controllers/<name>.toml`` → the controller's frozen config.

A preset is a flat TOML table whose keys are exactly the fields of the controller's
config dataclass, plus an optional ``controller = "<name>"`` selector (default: the
file's stem). An unknown key, a wrong type or a value out of range raises
``ConfigError(path, field, value, allowed)`` before anything runs.

Lookup order (ARCHITECTURE.md): a given existing path first, then the repo-root
``controllers/`` next to the source tree, then the packaged copy
``tipguard/_data/controllers``.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

from tipguard.control import CONTROLLERS, controller_classes
from tipguard.errors import ConfigError, ValidationError

_PACKAGE_DIR = Path(__file__).resolve().parent.parent


def preset_dirs() -> list[Path]:
    """Folders searched for presets: repo-root ``controllers/``, then packaged data."""
    return [_PACKAGE_DIR.parent.parent / "controllers", _PACKAGE_DIR / "_data" / "controllers"]


def available_presets() -> list[str]:
    """Names of the presets found (stems of ``*.toml``)."""
    names: set[str] = set()
    for d in preset_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.toml"))
    return sorted(names)


def find_preset(name_or_path: str | Path) -> Path:
    """Resolve a preset name or path to an existing file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.is_file():
        return p
    if p.is_file():
        return p
    for d in preset_dirs():
        candidate = d / f"{p.stem if p.suffix == '.toml' else str(name_or_path)}.toml"
        if candidate.is_file():
            return candidate
    raise ConfigError(name_or_path, "preset", str(name_or_path),
                      f"an existing .toml file or one of {available_presets()}")


def _expected(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(path: Any, name: str, value: Any, tp: Any) -> Any:
    """Check a TOML value against a field type (float, int, bool, str, tuple[float, ...])."""
    origin = typing.get_origin(tp)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(path, name, value, "a number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(path, name, value, "an integer")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, name, value, "true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, name, value, "a string")
        return value
    if origin is tuple:
        if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            raise ConfigError(path, name, value, "an array of numbers")
        return tuple(float(v) for v in value)
    if origin in (typing.Union, types.UnionType):
        errors = []
        for arg in typing.get_args(tp):
            try:
                return _coerce(path, name, value, arg)
            except ConfigError as exc:
                errors.append(exc.allowed)
        raise ConfigError(path, name, value, " or ".join(errors))
    return value


def config_from_mapping(config_class: type, data: dict[str, Any], path: Any = "<dict>") -> Any:
    """Build ``config_class`` from a flat mapping with strict keys and types."""
    hints = typing.get_type_hints(config_class)
    allowed = {f.name for f in dataclasses.fields(config_class)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in allowed:
            raise ConfigError(path, key, value, f"one of the keys {sorted(allowed)}",
                              "unknown key")
        kwargs[key] = _coerce(path, key, value, hints[key])
    try:
        return config_class(**kwargs)
    except ConfigError:
        raise
    except ValidationError as exc:
        raise ConfigError(path, exc.field, exc.value, exc.allowed) from exc


def load_preset(name_or_path: str | Path) -> tuple[str, Any]:
    """Read a preset: (controller name, validated config)."""
    path = find_preset(name_or_path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "<toml>", str(exc), "valid TOML") from exc
    name = data.pop("controller", path.stem)
    if name not in CONTROLLERS:
        raise ConfigError(path, "controller", name, f"one of {sorted(CONTROLLERS)}")
    _, config_class = controller_classes(name)
    return name, config_from_mapping(config_class, data, path)
