"""Agent variants: the rows of the results table (paper Table 1 and its ablations) as config, one YAML per agent.

    variant = load_variant("config/agents/mv_mwm.yaml")          # or a name: load_variant("mv_mwm")
    variant = load_variant("clip_wm", ["sense.pretrained_checkpoint=/models/clip_b16.pt"])   # --agent-set
    cfg = variant.section("agent", preset="cpu")                # the section's preset, then the variant's overrides

A variant file holds ``description`` (one line) and ``sections``: config section -> field overrides (dotted keys
allowed), layered over whatever preset the run picks, so one variant runs at every size (``--preset cpu|tiny|
paper``). Only the sections a run loads for an agent may be set (:data:`VARIANT_SECTIONS`); every key is checked
against its dataclass when the variant is loaded, so a typo fails naming the file. ``robohorizon`` (no file
needed) is the full agent with no overrides.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping, Sequence

from robohorizon_nodes.config import (CONFIG_DIR, ConfigError, expand_dotted, load_section, merge, parse_override,
                                      read_yaml)

VARIANT_DIR = CONFIG_DIR / "agents"
VARIANT_SECTIONS = ("recognize", "sense", "agent", "bc", "replay", "train")
FULL_AGENT = "robohorizon"


@dataclasses.dataclass(frozen=True)
class AgentVariant:
    name: str
    description: str
    overrides: dict[str, dict[str, Any]]          # section -> nested overrides
    path: str = ""                                # the YAML it came from ("" = the full agent, no file)

    def section_overrides(self, name: str, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The variant's overrides of section ``name`` with ``extra`` (e.g. a run's own settings) on top."""
        return merge(self.overrides.get(name, {}), expand_dotted(extra or {}))

    def section(self, name: str, preset: str | None = None, overrides: Mapping[str, Any] | None = None):
        """Section ``name``: its preset, then the variant's overrides, then ``overrides``."""
        return load_section(name, preset=preset, overrides=self.section_overrides(name, overrides))

    def to_json(self) -> dict:
        return {"name": self.name, "description": self.description, "path": self.path, "overrides": self.overrides}


def variant_names() -> list[str]:
    return sorted(p.stem for p in VARIANT_DIR.glob("*.yaml"))


def _variant_path(spec: str) -> Path:
    path = Path(spec)
    if path.suffix in (".yaml", ".yml") or path.is_file():
        return path
    return VARIANT_DIR / f"{spec}.yaml"


def load_variant(spec: str | None = None, extra: Sequence[str] = ()) -> AgentVariant:
    """The variant named ``spec`` (a file or a name in config/agents/; None = the full agent) with ``extra``
    ``section.key=value`` overrides (``--agent-set``) on top. ConfigError names the file and key of any mistake."""
    if spec in (None, "", FULL_AGENT) and not (VARIANT_DIR / f"{FULL_AGENT}.yaml").is_file():
        name, description, overrides, where = FULL_AGENT, "RoboHorizon (full)", {}, ""
    else:
        path = _variant_path(spec or FULL_AGENT)
        if not path.is_file():
            raise ConfigError(f"agent config {spec!r}: no file {path}; known: {', '.join(variant_names())}")
        data = read_yaml(path)
        unknown = set(data) - {"description", "sections"}
        if unknown:
            raise ConfigError(f"{path}: unknown top-level key(s) {sorted(unknown)}; only description and sections")
        name, description, where = path.stem, str(data.get("description", "")), str(path)
        sections = data.get("sections") or {}
        if not isinstance(sections, dict):
            raise ConfigError(f"{path}: sections must map section names to overrides")
        overrides = {str(k): expand_dotted(v or {}) for k, v in sections.items()}
    for item in extra:
        key, value = parse_override(item)
        section, dot, field = key.partition(".")
        if not dot:
            raise ConfigError(f"--agent-set {item!r}: expected SECTION.KEY=VALUE, e.g. sense.pretrained_checkpoint=P")
        overrides[section] = merge(overrides.get(section, {}), expand_dotted({field: value}))
    for section, values in overrides.items():
        if section not in VARIANT_SECTIONS:
            raise ConfigError(f"{where or 'agent config'}: section {section!r} cannot be set by an agent config; "
                              f"choose from {', '.join(VARIANT_SECTIONS)}")
        try:
            load_section(section, overrides=values)
        except ConfigError as exc:
            raise ConfigError(f"{where or 'agent config'}: sections.{section}: {exc}") from exc
    return AgentVariant(name, description, overrides, where)
