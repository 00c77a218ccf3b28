"""One config system everywhere: the registry loads any section in a fresh process, the dataclass is the only
source of defaults, and every field of every section can be set by ``--set key=value``, by a ROS parameter
(``-p`` or ``--params-file``) and from a YAML preset -- and, one field per section, reaches the code that uses it.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import subprocess
import sys
import typing

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from robohorizon_nodes import config, graph_names
from robohorizon_nodes.cli.config_args import add_config_arguments, config_from_args
from robohorizon_nodes.config import ConfigError, load_section, section_class, section_names
from robohorizon_nodes.ros.params import declare_section, field_parameters, to_parameter_value
from tests.ros_harness import ROOT, unique_domain_id

# Values the validators accept, for fields whose generic "changed" value would not be valid.
CHOICES = {"backend": "openai", "masking": "view_random", "segments": "fixed_clip", "reward_source": "episode",
           "stored_views": ("front",), "encoder": "attention", "precision": "bf16", "insert_error_buffer": 400.0,
           "reward_variant": "manual", "imagination": "fixed", "imag_starts": "demo", "representation": "tcn",
           "device": "cpu", "policy_views": ("front", "wrist")}


def _module_missing(name: str) -> bool:
    try:
        return importlib.util.find_spec(config.SECTIONS[name].partition(":")[0]) is None
    except ModuleNotFoundError:  # its package does not exist yet
        return True


def available_sections() -> list[str]:
    """Every section whose module exists (the registry may name a section whose module is not installed)."""
    return [n for n in section_names() if not _module_missing(n)]


def test_a_section_whose_module_is_missing_fails_only_when_asked_for_naming_it():
    for name in section_names():
        if _module_missing(name):
            with pytest.raises(ConfigError, match=config.SECTIONS[name].partition(":")[0]):
                section_class(name)
    assert {"sim", "recognize", "sense"} <= set(available_sections())


def test_every_section_loads_in_a_fresh_process_that_imported_nothing_else():
    script = ("import sys\nfrom robohorizon_nodes.config import SECTIONS, load_section\n"
              "assert not [m for m in sys.modules if m.startswith('robohorizon_nodes.') and m != "
              "'robohorizon_nodes.config'], sorted(sys.modules)\n"
              f"for name in {available_sections()!r}:\n    print(name, type(load_section(name)).__name__)\n")
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [w for n in available_sections()
                                  for w in (n, config.SECTIONS[n].partition(":")[2])]


def test_no_yaml_has_a_defaults_block():
    files = sorted(config.CONFIG_DIR.glob("*.yaml"))
    assert {f.stem for f in files} >= {"sim", "recognize", "sense"}
    for path in files:
        data = yaml.safe_load(path.read_text()) or {}
        assert set(data) <= {"presets"}, f"{path.name}: only presets: belongs in YAML, got {sorted(data)}"


@pytest.mark.parametrize("name", available_sections())
def test_a_preset_sets_only_what_differs_from_the_defaults(name):
    """Each default lives in its dataclass; a preset key that restates it is a second copy that can drift."""
    defaults = dataclasses.asdict(section_class(name)())
    for preset, values in config.read_presets(name).items():
        restated = [k for k, v in values.items() if not isinstance(v, dict) and k in defaults
                    and (defaults[k] == v or (isinstance(defaults[k], tuple) and list(defaults[k]) == v))]
        assert not restated, f"config/{name}.yaml preset {preset!r} restates the defaults of {restated}"


@pytest.mark.parametrize("name", available_sections())
def test_load_section_without_a_preset_equals_the_dataclass_defaults(name):
    assert load_section(name) == section_class(name)()
    for preset in config.presets_of(name):  # and every preset at least loads and validates
        load_section(name, preset=preset)


# ---- every field, three ways ----------------------------------------------------------------------------------
def _changed(value, hint, field: str):
    """A valid value different from ``value`` for a field of type ``hint``."""
    hint = next((a for a in typing.get_args(hint) if a is not type(None)), hint) if value is None else hint
    if field.rsplit(".", 1)[-1] in CHOICES:
        return CHOICES[field.rsplit(".", 1)[-1]]
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        if field.endswith(("width", "heads", "resolution")):  # multiples of each other / of 16
            return value * 2
        return value - 1 if field == "masked_views" else value + 1  # at most 3 of 4 views masked
    if isinstance(value, float):
        return round(value * 0.5, 6) if value else 0.5
    if isinstance(value, str):
        return value + "_changed"
    if isinstance(value, tuple) and not value:   # an empty tuple[X, ...]: one element of X
        return ({int: 7, float: 0.5, str: "x"}[typing.get_args(hint)[0]],)
    if isinstance(value, tuple):
        return tuple(_changed(v, type(v), field) for v in value)
    if value is None:
        return {int: 7, float: 0.5, str: "x"}[hint]
    raise AssertionError(f"{field}: no changed value for {value!r}")


def leaf_cases():
    cases = []
    for name in available_sections():
        cls = section_class(name)
        flat = {}
        for fp in field_parameters(cls):
            obj = cls()
            for part in fp.name.split("."):
                obj = getattr(obj, part)
            flat[fp.name] = (fp, obj)
        for field, (fp, default) in flat.items():
            cases.append(pytest.param(name, fp, default, _changed(default, fp.hint, field), id=f"{name}.{field}"))
    return cases


def _get(cfg, dotted: str):
    for part in dotted.split("."):
        cfg = getattr(cfg, part)
    return cfg


def _valid(name, field, value) -> bool:
    try:
        load_section(name, overrides={field: value})
        return True
    except ConfigError:
        return False


@pytest.mark.parametrize("name,fp,default,value", leaf_cases())
def test_every_field_is_settable_by_cli_yaml_and_ros_parameter(name, fp, default, value, tmp_path):
    assert value != default and _valid(name, fp.name, value)
    # --set key=value through the shared CLI options
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, name, default_preset=None)
    text = yaml.safe_dump(list(value) if isinstance(value, tuple) else value, default_flow_style=True).strip()
    text = text.removesuffix("\n...").strip()
    args = parser.parse_args(["--set", f"{fp.name}={text}"])
    assert _get(config_from_args(args, name), fp.name) == value
    # a YAML preset
    nested = config.expand_dotted({fp.name: list(value) if isinstance(value, tuple) else value})
    (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump({"presets": {"mine": nested}}))
    assert _get(load_section(name, preset="mine", config_dir=tmp_path), fp.name) == value
    # a ROS parameter
    context = Context()
    rclpy.init(context=context, domain_id=unique_domain_id())
    try:
        node = Node("params_probe", context=context, parameter_overrides=[
            Parameter(fp.name, value=to_parameter_value(value, fp))])
        assert _get(declare_section(node, name, default_preset=""), fp.name) == value
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def _node_from_ros_args(ros_args: list[str], section: str):
    context = Context()
    rclpy.init(context=context, domain_id=unique_domain_id(), args=["probe", "--ros-args", *ros_args])
    try:
        node = Node("probe_node", context=context)
        try:
            return declare_section(node, section)
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_ros_args_p_and_params_file_set_fields_with_the_documented_mapping(tmp_path):
    cfg = _node_from_ros_args(["-p", "max_delta_m:=0.01", "-p", "max_steps:=12", "-p", "front_camera.fov_deg:=40",
                               "-p", "arm_force_n:=[80, 80, 80, 80, 10, 10, 10]", "-p", "preset:=paper"], "sim")
    assert (cfg.max_delta_m, cfg.max_steps, cfg.front_camera.fov_deg) == (0.01, 12, 40.0)
    assert cfg.arm_force_n == (80.0,) * 4 + (10.0,) * 3 and cfg.resolution == 96  # preset under the -p values
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"probe_node": {"ros__parameters": {"resolution": 32, "max_steps": "none"}},
                                      "/**": {"ros__parameters": {"substeps": 4}}}))
    cfg = _node_from_ros_args(["--params-file", str(params)], "sim")
    assert (cfg.resolution, cfg.max_steps, cfg.substeps) == (32, None, 4)
    with pytest.raises(ConfigError, match="resolution must be within 16..512"):
        _node_from_ros_args(["-p", "resolution:=8"], "sim")
    with pytest.raises(ConfigError, match="max_delta_m: expected a number"):
        _node_from_ros_args(["-p", "max_delta_m:=far"], "sim")


# ---- one field per section reaches the code that uses it ----------------------------------------------------
def test_sim_max_delta_m_as_a_ros_parameter_changes_what_sim_node_accepts(ros):
    from robohorizon_nodes.nodes.sim_node import SimNode
    from tests.test_sim_node import Actor

    ros.add(SimNode(context=ros.context, parameter_overrides=[
        Parameter("max_delta_m", value=0.01), Parameter("resolution", value=16)]))
    actor = Actor(ros)
    assert actor.reset(seed=0).ok
    assert actor.send([0.015, 0.0, 0.0, 1.0]).status.startswith("rejected")  # 0.015 < the default 0.02
    assert not actor.send([0.009, 0.0, 0.0, 1.0]).status.startswith("rejected")


def test_sense_keyframe_threshold_as_a_ros_parameter_changes_what_keyframe_node_answers(ros):
    from robohorizon_msgs.srv import SegmentKeyframes
    from robohorizon_nodes.nodes.keyframe_node import KeyframeNode

    peer = ros.add(Node("peer", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
    vel = np.full((30, 7), 0.5, np.float32)
    request = SegmentKeyframes.Request(episode_index=-1, joint_dim=7, joint_vel=vel.ravel().tolist(),
                                       gripper_open=[1.0] * 30)
    answers = []
    for threshold in (0.1, 0.6):  # 0.5 rad/s everywhere: never stopped at 0.1, always stopped at 0.6
        node = ros.add(KeyframeNode(context=ros.context, parameter_overrides=[
            Parameter("keyframe_vel_threshold", value=threshold)]))
        client = peer.create_client(SegmentKeyframes, "/robohorizon/keyframe_node/segment")
        answers.append(list(ros.call(client, request).keyframes))
        peer.destroy_client(client)
        ros.nodes.remove(node)
        ros.executor.remove_node(node)
        node.destroy_node()
    assert answers[0] == [29]
    assert len(answers[1]) > 1 and answers[1][-1] == 29


def test_recognize_stage_bonus_as_a_ros_parameter_changes_the_reward_service_program(ros, tmp_path):
    from robohorizon_msgs.srv import GenerateReward
    from robohorizon_nodes.data.episode_store import EpisodeStore
    from robohorizon_nodes.nodes.reward_node import RewardNode
    from tests.recognize_demos import expert_demos

    store = EpisodeStore(tmp_path / "demos")
    for ep in expert_demos("phone_on_base"):
        store.append(ep)
    ros.add(RewardNode(context=ros.context, parameter_overrides=[
        Parameter("stage_bonus", value=3.5), Parameter("run_dir", value=str(tmp_path / "run")),
        Parameter("demo_store", value=str(store.root))]))
    peer = ros.add(Node("peer", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
    client = peer.create_client(GenerateReward, "/robohorizon/reward_node/generate")
    response = ros.call(client, GenerateReward.Request(task="phone_on_base"), timeout_s=60)
    assert response.ok, response.message
    assert "STAGE_BONUS = 3.5" in response.program and "STAGE_BONUS = 5.0" not in response.program


def test_sense_field_by_cli_set_reaches_the_model(tmp_path):
    """`robohorizon pretrain --set width=64 --set heads=2`: the parsed config builds a 64-wide encoder."""
    from robohorizon_nodes.cli.pretrain import add_arguments
    from robohorizon_nodes.sense.kmv_mae import KMVMAE

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--task", "t", "--demos", "d", "--out", "o", "--set", "width=64", "--set", "heads=2"])
    model = KMVMAE(config_from_args(args, "sense"))
    assert dataclasses.asdict(model.cfg)["width"] == 64
    assert any(p.shape[-1] == 64 for p in model.parameters())
