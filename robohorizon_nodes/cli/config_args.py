"""``--preset`` and ``--set key=value`` for a verb that uses a config section: the same two options everywhere.

    add_config_arguments(parser, "sim", default_preset="cpu")
    cfg = config_from_args(args, "sim", overrides={"resolution": 96})   # --set wins over ``overrides``

``--set`` takes any field of the section (dotted for nested ones: ``--set front_camera.fov_deg=50``); the value
is parsed as YAML (``96``, ``true``, ``[1, 2]``). A bad key or value raises ConfigError naming it.
"""

from __future__ import annotations

import argparse
from typing import Any, Mapping

from robohorizon_nodes.config import load_section, parse_override


def add_config_arguments(parser: argparse.ArgumentParser, section: str, default_preset: str | None,
                         preset_help: str = "") -> None:
    default = f"default {default_preset}" if default_preset else "default: none, the dataclass defaults"
    parser.add_argument("--preset", default=default_preset,
                        help=f"config/{section}.yaml preset ({default}){'; ' + preset_help if preset_help else ''}")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help=f"override any {section} config field, e.g. --set KEY=VALUE (repeatable; nested "
                             "fields with dots)")


def config_from_args(args: argparse.Namespace, section: str, overrides: Mapping[str, Any] | None = None):
    """Section ``section``: its defaults, ``--preset``, then ``overrides`` (from a verb's own flags), then ``--set``."""
    values = dict(overrides or {})
    values.update(dict(parse_override(s) for s in args.set))
    return load_section(section, preset=args.preset or None, overrides=values)
