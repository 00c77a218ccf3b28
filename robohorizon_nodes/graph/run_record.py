"""What a graph run directory records about itself: the resolved config, package versions and the git sha.

``resolve_sections(preset)``: one ``--preset`` name -> the preset (and overrides) each config section runs with.
The `train` section names the presets of `agent` and `replay` (``agent_preset``, ``replay_preset``), exactly as the one-process trainer reads them, so ``--preset tiny`` means the same in both;
every other section takes the preset of that name if it has one, else none (its dataclass defaults).
``write_run_record(run_dir, ...)`` writes ``config.yaml`` (every section, every field) and ``versions.json``
atomically (temp + fsync + rename), so a reader never sees half a file.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import yaml

from robohorizon_nodes.config import ConfigError, load_section, presets_of, section_names
from robohorizon_nodes.data.atomic import atomic_write_text

PACKAGES = ("torch", "numpy", "pybullet", "mcap", "mcap-ros2-support", "supervisor", "ros-jazzy-rclpy", "PyYAML")


@dataclasses.dataclass(frozen=True)
class SectionChoice:
    """The preset (None = dataclass defaults) and overrides one config section runs with."""

    preset: str | None
    overrides: dict[str, Any]


def resolve_sections(preset: str, train_overrides: dict[str, Any] | None = None,
                     variant_overrides: dict[str, dict[str, Any]] | None = None) -> dict[str, SectionChoice]:
    """Section name -> SectionChoice for ``--preset preset``, an agent variant's per-section overrides
    (``--agent-config``, train/variants.py) and the `train` section's ``train_overrides`` (``--set``, over the
    variant's); ConfigError if `train` has no such preset or field. Overrides come back as dotted keys (ROS names)."""
    variant = {name: _dotted(values) for name, values in (variant_overrides or {}).items()}
    train_overrides = {**variant.get("train", {}), **dict(train_overrides or {})}
    train = load_section("train", preset=preset, overrides=train_overrides)
    choices = {"train": SectionChoice(preset, train_overrides),
               "agent": SectionChoice(train.agent_preset or None, variant.get("agent", {})),
               "replay": SectionChoice(train.replay_preset or None, variant.get("replay", {}))}  # resolution: MAE's
    for name in section_names():
        if name not in choices:
            choices[name] = SectionChoice(preset if preset in presets_of(name) else None, variant.get(name, {}))
    return choices


def _dotted(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            out.update(_dotted(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def resolved_config(choices: dict[str, SectionChoice]) -> dict[str, Any]:
    """Every section's every field, as run (YAML-ready), with the preset that produced it."""
    out = {}
    for name, choice in sorted(choices.items()):
        cfg = load_section(name, preset=choice.preset, overrides=choice.overrides)
        out[name] = {"preset": choice.preset, "overrides": choice.overrides, "values": _plain(dataclasses.asdict(cfg))}
    return out


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def git_sha(root: Path) -> str:
    """HEAD's sha, with ``-dirty`` when the tree has uncommitted changes; ``unknown`` outside a git checkout."""
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return sha + ("-dirty" if dirty else "")


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def write_run_record(run_dir: Path, choices: dict[str, SectionChoice], graph: dict[str, Any], root: Path) -> None:
    """``config.yaml`` (the graph's settings + every section) and ``versions.json`` (packages, git sha, argv)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    config = {"graph": _plain(graph), "sections": resolved_config(choices)}
    atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(config, sort_keys=False))
    versions = {"git_sha": git_sha(root), "packages": package_versions(), "argv": sys.argv}
    atomic_write_text(run_dir / "versions.json", json.dumps(versions, indent=1))
