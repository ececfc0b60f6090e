"""Controller presets: ``controllers/<name>.toml`` → the controller's frozen config.

A preset is a flat TOML table whose keys are exactly the fields of the controller's
config dataclass, plus an optional ``controller = "<name>"`` selector (default: the
file's stem) and an optional ``base = "<preset name or path>"``: the preset is then its
base with the keys it sets replaced (a path is relative to the preset's own folder; bases
may chain, not circularly; a ``controller`` it names must be its base's). An unknown key, a
wrong type or a value out of range raises ``ConfigError(path, field, value, allowed)``
before anything runs.

Lookup order (ARCHITECTURE.md): a given existing path first, then the repo-root
``controllers/`` next to the source tree, then the packaged copy
``tipguard/_data/controllers``.
"""

from __future__ import annotations

import tomllib
import types
import typing
from pathlib import Path
from typing import Any

from tipguard.control import CONTROLLERS, controller_classes
from tipguard.control.base import Controller, ControllerConfig, ControllerContext, machine_config
from tipguard.errors import ConfigError, ValidationError
from tipguard.toml_writer import toml_value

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
    hints = config_class.preset_keys()
    allowed = set(hints)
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


def _read_toml(path: Path, text: str | None = None) -> dict[str, Any]:
    """The TOML table of ``path`` (or of its ``text``, already read)."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8") if text is None else text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "<toml>", str(exc), "valid TOML") from exc


def preset_mapping(name_or_path: str | Path) -> tuple[Path, dict[str, Any]]:
    """(file, keys) of a preset with its ``base`` chain resolved: the base's keys, those
    of the preset over them, and ``controller`` always set. Values are not validated
    (``load_preset`` does)."""
    return _mapping(find_preset(name_or_path), ())


#: the margin keys in newtons; a preset that sets one gives up a base's relative margins
ABSOLUTE_MARGIN_KEYS: tuple[str, ...] = ("tof_min", "tof_opt", "warn_margin")


def absolute_margins_over(own: typing.Mapping[str, Any], merged: dict[str, Any],
                          path: Any) -> None:
    """Margins in newtons (``tof_min``, ...) set over a preset with relative margins
    (``margin_share`` > 0, ``ControllerConfig.for_machine``) replace them: ``merged``
    gets ``margin_share = 0`` unless ``own`` sets ``margin_share`` too, which is an error
    when both are set to act.

    Raises:
        ConfigError: ``own`` sets ``margin_share`` > 0 together with a key in newtons.
    """
    absolute = [k for k in ABSOLUTE_MARGIN_KEYS if k in own]
    if not absolute:
        return
    share = own.get("margin_share")
    if share is None:
        if merged.get("margin_share", 0.0):
            merged["margin_share"] = 0.0
        return
    if isinstance(share, (int, float)) and not isinstance(share, bool) and share > 0.0:
        raise ConfigError(path, absolute[0], own[absolute[0]],
                          "not set together with margin_share > 0 (the margins are then "
                          "derived from the machine; set margin_share = 0 for newtons)")


def _mapping(path: Path, seen: tuple[Path, ...]) -> tuple[Path, dict[str, Any]]:
    data = _read_toml(path)
    base = data.pop("base", None)
    if base is None:
        absolute_margins_over(data, {}, path)
        data.setdefault("controller", path.stem)
        return path, data
    def allowed() -> str:  # the folders are listed only for an error
        return f"a preset name ({', '.join(available_presets())}) or a path to a .toml file"

    if not isinstance(base, str) or not base:
        raise ConfigError(path, "base", base, allowed())
    local = path.parent / base
    try:
        base_path = find_preset(local if local.suffix == ".toml" and local.is_file() else base)
    except ConfigError as exc:
        raise ConfigError(path, "base", base, allowed(), "no such preset") from exc
    chain = (*seen, path.resolve())
    if base_path.resolve() in chain:
        raise ConfigError(path, "base", base,
                          "a preset that does not lead back to this one through its bases",
                          "circular base")
    _, merged = _mapping(base_path, chain)
    own = data.get("controller", merged["controller"])
    if own != merged["controller"]:
        raise ConfigError(path, "controller", own,
                          f"{merged['controller']!r}, the controller of its base {base!r}")
    merged.update(data)
    absolute_margins_over(data, merged, path)
    return path, merged


def preset_text(name_or_path: str | Path) -> str:
    """The TOML text a preset stands for, self-contained: the file as it is, or, for a
    preset with a ``base``, its resolved keys (``preset_mapping``) — what a campaign
    snapshot carries to a worker that may not have the base."""
    path = find_preset(name_or_path)
    text = path.read_text(encoding="utf-8")
    if "base" not in _read_toml(path, text):
        return text
    _, data = preset_mapping(path)
    return preset_toml(data, f"# {path.name} with its base resolved\n")


def preset_toml(data: typing.Mapping[str, Any], head: str = "") -> str:
    """A flat preset's TOML text: ``head``, then one ``key = value`` line per key."""
    return head + "".join(f"{k} = {toml_value(v)}\n" for k, v in data.items())


#: The solver settings of a repeatable run (``repeatable_text``): no CPU deadline
#: (``deadline_fraction`` 0: every QP runs to convergence or ``max_iter``) and time-outs
#: far above any solve (10 s warm, 100 s cold, the validated maxima) [-, ms, ms].
ITERATION_BUDGET: typing.Mapping[str, float] = types.MappingProxyType(
    {"deadline_fraction": 0.0, "time_limit_ms": 1e4, "cold_time_limit_ms": 1e5})


def iteration_budget(name_or_path: str | Path) -> dict[str, float]:
    """The ``ITERATION_BUDGET`` fields that a preset's controller has (``tof_mpc``: all
    three; any other controller: none) — the overrides of a repeatable run
    (``repeatable_text``; ``--repeatable`` of ``tipguard run / compare / tune``)."""
    return _budget_fields(preset_mapping(name_or_path)[1].get("controller"))


def _budget_fields(controller: Any) -> dict[str, float]:
    if controller not in CONTROLLERS:
        return {}  # load_preset names the bad controller
    _, config_class = controller_classes(controller)
    names = config_class.preset_keys()
    return {k: v for k, v in ITERATION_BUDGET.items() if k in names}


def repeatable_text(name_or_path: str | Path) -> str:
    """``preset_text`` with the solver on its iteration budget alone (``iteration_budget``
    set; a preset without those fields as it is).

    A controller whose QP is cut by a CPU deadline or failed by a CPU time-out acts on an
    iterate that depends on how fast the machine happened to be (``OsqpSolver.solve``):
    with this text a closed-loop run is a function of its inputs alone — the same on any
    machine, under any load — at the price of no longer enforcing the real-time budget
    (step times are still measured and reported). For tests, tuning and reproducible
    campaigns (``--repeatable``), not for a machine.
    """
    path, data = preset_mapping(name_or_path)
    keys = _budget_fields(data.get("controller"))
    if not keys:
        return preset_text(name_or_path)
    return preset_toml({**data, **keys},
                       f"# {path.name}, repeatable: {', '.join(keys)} set (iteration budget)\n")


def load_preset(name_or_path: str | Path) -> tuple[str, Any]:
    """Read a preset (its ``base`` chain resolved): (controller name, validated config)."""
    path, data = preset_mapping(name_or_path)
    name = data.pop("controller")
    if name not in CONTROLLERS:
        raise ConfigError(path, "controller", name, f"one of {sorted(CONTROLLERS)}")
    _, config_class = controller_classes(name)
    return name, config_from_mapping(config_class, data, path)


def build_controller(spec: Any, context: ControllerContext) -> Controller:
    """A controller from a config dataclass, a registered name or a preset path."""
    if isinstance(spec, ControllerConfig):
        cls, _ = controller_classes(type(spec).name)
        return cls(machine_config(spec, context), context)
    if isinstance(spec, (str, Path)):
        name, config = load_preset(spec)
        cls, _ = controller_classes(name)
        return cls(machine_config(config, context), context)
    raise ValidationError("controller_or_preset", spec,
                          f"a Controller, a config dataclass, one of {sorted(CONTROLLERS)} "
                          "or a preset path")
