"""Config sections as ROS parameters: every field of a section is a parameter of the node that uses it.

    cfg = declare_section(node, "sim")            # declares `preset` and every SimConfig field, returns SimConfig
    p = declare_node_parameters(node, {"task": "phone_on_base", "seed": 0})   # the node's own parameters

So ``--ros-args -p <field>:=<value>`` sets any field, and ``--ros-args --params-file FILE.yaml`` (a standard
ROS 2 parameter file, ``node_name: {ros__parameters: {...}}`` or ``/**:``) sets many at once. The ``preset``
parameter (config/<section>.yaml) is read first; the preset's values become the declared defaults, so
``ros2 param get`` shows what the node really runs with, and a field given on the command line wins over the
preset. The values read back go through :func:`robohorizon_nodes.config.from_dict`, so the dataclass's
checks apply and a bad value fails start-up with one :class:`ConfigError` naming the field.

Field type -> ROS parameter (all declared with ``dynamic_typing`` so that ``-p max_delta_m:=1`` (an integer)
reaches ``from_dict``, which converts it or names the field in its error):

- ``bool`` / ``int`` / ``float`` / ``str`` -> BOOL / INTEGER / DOUBLE / STRING.
- ``tuple[X, ...]``, ``tuple[X, X, X]``, ``list[X]`` of those -> the matching ``*_ARRAY`` (``-p eye_m:=[0.5,0,1]``);
  a fixed-length tuple's length is checked by ``from_dict``.
- ``X | None`` -> the parameter of X when the value is set; ``None`` is a parameter with no value
  (PARAMETER_NOT_SET, as ``ros2 param get`` prints it). ``-p max_steps:=200`` sets it; ``-p max_steps:=none``
  (also ``null``, ``~`` or an empty string) makes it None again.
- a nested dataclass -> one parameter per inner field, dotted: ``front_camera.fov_deg``.
- anything else (``dict``, ``Any``, nested lists) -> STRING holding YAML, e.g. ``-p weights:="{a: 1}"``.
"""

from __future__ import annotations

import array
import dataclasses
import typing
from typing import Any, Mapping

import yaml
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from robohorizon_nodes.config import ConfigError, expand_dotted, from_dict, load_section, section_class

_NONE_TEXT = ("", "none", "null", "~")


@dataclasses.dataclass(frozen=True)
class FieldParameter:
    """One leaf field of a section as a ROS parameter: dotted ``name``, its type ``hint`` and how it travels."""

    name: str
    hint: Any
    optional: bool      # ``X | None``
    as_yaml: bool       # carried as a YAML string (types ROS parameters cannot hold)


def field_parameters(cls: type, prefix: str = "") -> list[FieldParameter]:
    """The leaf fields of dataclass ``cls`` (nested dataclasses flattened with dots), in declaration order."""
    hints = typing.get_type_hints(cls)
    out: list[FieldParameter] = []
    for field in dataclasses.fields(cls):
        hint, optional = _strip_optional(hints[field.name])
        name = f"{prefix}{field.name}"
        if dataclasses.is_dataclass(hint):
            out.extend(field_parameters(hint, prefix=f"{name}."))
        else:
            out.append(FieldParameter(name, hint, optional, not _ros_native(hint)))
    return out


def declare_section(node: Node, section: str, default_preset: str = "cpu", prefix: str = ""):
    """Declare ``{prefix}preset`` and every field of config ``section`` on ``node``; return the dataclass built
    from the parameter values (ConfigError naming the field for a bad one)."""
    cls = section_class(section)
    preset = node.declare_parameter(f"{prefix}preset", default_preset).value
    base = load_section(section, preset=preset or None)
    flat_defaults = _flatten(dataclasses.asdict(base))
    values: dict[str, Any] = {}
    for fp in field_parameters(cls):
        default = to_parameter_value(flat_defaults[fp.name], fp)
        descriptor = ParameterDescriptor(dynamic_typing=True,
                                         description=f"config/{section}.yaml {fp.name} ({_type_text(fp)})")
        value = node.declare_parameter(f"{prefix}{fp.name}", default, descriptor).value
        values[fp.name] = from_parameter_value(value, fp)
    where = f"{node.get_name()}: ROS parameters of config section {section!r} (preset {preset or 'none'})"
    return from_dict(cls, expand_dotted(values), where=where)


def declare_node_parameters(node: Node, defaults: Mapping[str, Any]) -> dict[str, Any]:
    """Declare a node's own parameters (task, output path, ...) with their defaults; return their values."""
    return {name: node.declare_parameter(name, default).value for name, default in defaults.items()}


def to_parameter_value(value: Any, fp: FieldParameter) -> Any:
    """A config value as a ROS parameter value (None -> not set, tuples -> lists, others as YAML text)."""
    if value is None:
        return None
    if fp.as_yaml:
        return yaml.safe_dump(value, default_flow_style=True).strip()
    if isinstance(value, (tuple, list)):
        return list(value)
    return value


def from_parameter_value(value: Any, fp: FieldParameter) -> Any:
    """A ROS parameter value back to what ``from_dict`` expects for field ``fp``."""
    if fp.optional and (value is None or (isinstance(value, str) and value.strip().lower() in _NONE_TEXT)):
        return None
    if isinstance(value, array.array):  # rclpy hands numeric arrays back as array.array
        return value.tolist()
    if value is None and not fp.as_yaml and typing.get_origin(fp.hint) in (tuple, list):
        return []  # rcl reads `-p name:=[]` as a parameter with no value
    if fp.as_yaml and isinstance(value, str):
        try:
            return yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise ConfigError(f"ROS parameter {fp.name}: not valid YAML: {value!r} ({exc})") from exc
    return value


def _strip_optional(hint: Any) -> tuple[Any, bool]:
    args = typing.get_args(hint)
    if type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]), True
    return hint, False


def _ros_native(hint: Any) -> bool:
    if hint in (bool, int, float, str):
        return True
    if typing.get_origin(hint) in (tuple, list):
        items = {a for a in typing.get_args(hint) if a is not Ellipsis}
        return len(items) == 1 and items.pop() in (bool, int, float, str)
    return False


def _type_text(fp: FieldParameter) -> str:
    text = "YAML text" if fp.as_yaml else getattr(fp.hint, "__name__", str(fp.hint))
    if not fp.as_yaml and typing.get_origin(fp.hint) in (tuple, list):
        text = f"list of {[a for a in typing.get_args(fp.hint) if a is not Ellipsis][0].__name__}"
    return text + (", unset = none" if fp.optional else "")


def _flatten(values: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict) and value and all(isinstance(k, str) for k in value):
            nested = _flatten(value, f"{prefix}{key}.")
            out.update(nested)
            out.setdefault(f"{prefix}{key}", value)  # a dict-typed field is also its own (YAML) parameter
        else:
            out[f"{prefix}{key}"] = value
    return out
