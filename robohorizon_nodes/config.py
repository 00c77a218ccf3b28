"""One config system: typed dataclasses hold every default; ``config/<section>.yaml`` holds named presets.

The registry below knows every section and the module that defines it, and imports that module on demand, so
``load_section("sim")`` works in a fresh process that has imported nothing else. A section's dataclass carries
its defaults (with the reason for each beside the field); its YAML file holds only ``presets:`` (``cpu``,
``paper``, ...), each a partial mapping layered over those defaults. :func:`load_section` returns a validated
instance:

    cfg = load_section("sim", preset="cpu", overrides={"resolution": 96, "front_camera.fov_deg": 50})

Layering: dataclass defaults, then the preset, then ``overrides``; a nested dataclass field is merged key by
key, and an override key may name a nested field with dots (``front_camera.fov_deg``). Unknown keys and
values of the wrong type raise :class:`ConfigError` naming the file and the key, so a typo in a YAML file,
on the command line or in a ROS parameter fails loudly instead of being ignored.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import typing
from pathlib import Path
from typing import Any, Mapping, TypeVar

import yaml

T = TypeVar("T")

REPO_ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = Path(os.environ.get("ROBOHORIZON_CONFIG_DIR", REPO_ROOT / "config"))

# Every config section: name -> "module:Class". The module is imported only when the section is asked for,
# so a section whose module fails to import breaks only the callers of that section.
SECTIONS: dict[str, str] = {
    "sim": "robohorizon_nodes.sim.config:SimConfig",
    "recognize": "robohorizon_nodes.recognize.config:RecognizeConfig",
    "sense": "robohorizon_nodes.sense.config:SenseConfig",
    "agent": "robohorizon_nodes.act.config:AgentConfig",
    "bc": "robohorizon_nodes.act.bc_agent:BCConfig",
    "replay": "robohorizon_nodes.data.replay_config:ReplayConfig",
    "train": "robohorizon_nodes.train.config:TrainConfig",
    "franka": "robohorizon_nodes.hardware.config:FrankaConfig",
}


class ConfigError(ValueError):
    """A config file or override does not match its dataclass."""


def require(cfg: Any, names: tuple[str, ...], *, at_least: float | None = None, above: float | None = None,
            within: tuple[float, float] | None = None) -> None:
    """The bound checks every section's ``validate`` makes: each field in ``names`` must be ``>= at_least``,
    ``> above`` or in the closed interval ``within``; ValueError naming the first field that is not."""
    for name in names:
        value = getattr(cfg, name)
        if at_least is not None and not value >= at_least:
            raise ValueError(f"{name} must be >= {at_least}, got {value}")
        if above is not None and not value > above:
            raise ValueError(f"{name} must be > {above}, got {value}")
        if within is not None and not within[0] <= value <= within[1]:
            raise ValueError(f"{name} must be in [{within[0]}, {within[1]}], got {value}")


def register_section(name: str):
    """Class decorator marking a dataclass as config section ``name``; the row in :data:`SECTIONS` must name
    it (``module:Class``), so the registry, not import order, decides what a section is."""

    def check(cls: type[T]) -> type[T]:
        if not dataclasses.is_dataclass(cls):
            raise TypeError(f"{cls.__name__} must be a dataclass to be a config section")
        where = f"{cls.__module__}:{cls.__qualname__}"
        if SECTIONS.get(name) != where:
            listed = f"lists {SECTIONS[name]!r}" if name in SECTIONS else "has no row for it"
            raise TypeError(f"config section {name!r} is {where}, but robohorizon_nodes.config.SECTIONS {listed}")
        return cls

    return check


def section_names() -> list[str]:
    return sorted(SECTIONS)


def section_class(name: str) -> type:
    """The dataclass of section ``name``, importing its module on first use."""
    if name not in SECTIONS:
        raise ConfigError(f"no config section named {name!r}; known: {section_names()}")
    module_name, _, class_name = SECTIONS[name].partition(":")
    try:
        cls = getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"config section {name!r} is {SECTIONS[name]}, which cannot be imported: {exc}") from exc
    if not dataclasses.is_dataclass(cls):
        raise ConfigError(f"config section {name!r}: {SECTIONS[name]} is not a dataclass")
    return cls


def read_yaml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    with path.open() as f:
        data = yaml.safe_load(f) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data


def section_path(name: str, config_dir: Path | None = None) -> Path:
    return Path(config_dir or CONFIG_DIR) / f"{name}.yaml"


def read_presets(name: str, config_dir: Path | None = None) -> dict[str, dict[str, Any]]:
    """The ``presets:`` mapping of ``config/<name>.yaml`` ({} when the section has no file)."""
    path = section_path(name, config_dir)
    if not path.is_file():
        return {}
    data = read_yaml(path)
    extra = set(data) - {"presets"}
    if extra:
        hint = (" (defaults live in the dataclass now; move a changed value into a preset)"
                if "defaults" in extra else "")
        raise ConfigError(f"{path}: unknown top-level key(s) {sorted(extra)}; only 'presets' is read{hint}")
    presets = data.get("presets") or {}
    if not isinstance(presets, dict) or not all(isinstance(v, dict) or v is None for v in presets.values()):
        raise ConfigError(f"{path}: presets must map names to mappings")
    return {k: dict(v or {}) for k, v in presets.items()}


def presets_of(name: str, config_dir: Path | None = None) -> list[str]:
    return sorted(read_presets(name, config_dir))


def load_section(
    name: str,
    preset: str | None = None,
    overrides: Mapping[str, Any] | None = None,
    config_dir: Path | None = None,
):
    """Section ``name``: dataclass defaults, then preset ``preset`` of ``config/<name>.yaml``, then
    ``overrides`` (keys may be dotted paths into nested fields)."""
    cls = section_class(name)
    path = section_path(name, config_dir)
    presets = read_presets(name, config_dir)
    values = defaults_of(cls)
    if preset:
        if preset not in presets:
            raise ConfigError(f"{path}: no preset {preset!r}; available: {sorted(presets)}")
        values = merge(values, expand_dotted(presets[preset]))
    values = merge(values, expand_dotted(overrides or {}))
    return from_dict(cls, values, where=str(path))


def defaults_of(cls: type) -> dict[str, Any]:
    """The dataclass's defaults as a nested mapping (nested dataclasses as mappings)."""
    try:
        return dataclasses.asdict(cls())
    except TypeError as exc:
        raise ConfigError(f"{cls.__name__}: every field of a config section needs a default ({exc})") from exc


def expand_dotted(values: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1}`` -> ``{"a": {"b": 1}}``; plain keys unchanged."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        head, dot, rest = str(key).partition(".")
        if dot:
            inner = out.setdefault(head, {})
            if not isinstance(inner, dict):
                raise ConfigError(f"override {key!r}: {head!r} is set as a whole and by field at once")
            inner.update(expand_dotted({rest: value}))
        else:
            out[head] = value
    return out


def merge(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``update`` layered on; a mapping over a mapping (a nested dataclass) merges key by key.
    Unknown keys are kept, so :func:`from_dict` names them."""
    out = dict(base)
    for key, value in update.items():
        if isinstance(out.get(key), dict) and isinstance(value, Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def from_dict(cls: type[T], values: Mapping[str, Any], where: str = "config") -> T:
    """Build dataclass ``cls`` from a mapping, checking names and coercing/validating simple types."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(values) - set(fields)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)} for {cls.__name__}; known: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for key, value in values.items():
        kwargs[key] = _coerce(hints[key], value, f"{where}: {key}")
    try:
        obj = cls(**kwargs)
    except TypeError as exc:  # missing required field
        raise ConfigError(f"{where}: {exc}") from exc
    validate = getattr(obj, "validate", None)
    if callable(validate):
        try:
            validate()
        except ValueError as exc:
            raise ConfigError(f"{where}: {exc}") from exc
    return obj


def _coerce(hint: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is Any:
        return value
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError("; ".join(errors))
    if dataclasses.is_dataclass(hint):
        if isinstance(value, hint):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping for {hint.__name__}, got {value!r}")
        return from_dict(hint, value, where)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} items, got {len(value)}")
            return tuple(_coerce(a, v, where) for a, v in zip(args, value))
        item = args[0] if args else Any
        items = [_coerce(item, v, where) for v in value]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return dict(value)
    if hint is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"{where}: expected true/false, got {value!r}")
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        try:
            return int(value)
        except ValueError as exc:
            raise ConfigError(f"{where}: expected an integer, got {value!r}") from exc
    if hint is float:
        if isinstance(value, bool):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        try:
            return float(value)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: expected a number, got {value!r}") from exc
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` from the command line; the value is parsed as YAML (``96``, ``true``, ``[1, 2]``)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} must look like key=value")
    key, raw = text.split("=", 1)
    return key.strip(), yaml.safe_load(raw)


def to_dict(cfg: Any) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def with_overrides(cfg: T, overrides: Mapping[str, Any], where: str = "override") -> T:
    """A copy of config ``cfg`` with ``overrides`` (dotted keys allowed) layered on, validated again."""
    values = merge(dataclasses.asdict(cfg), expand_dotted(overrides))
    return from_dict(type(cfg), values, where=where)


def loaded_unless_given(name: str, cfg: T | None) -> T:
    """``cfg`` itself, or section ``name`` loaded from its YAML when ``cfg`` is None -- never the bare dataclass,
    so an edited preset file reaches callers that pass nothing."""
    return cfg if cfg is not None else load_section(name)
