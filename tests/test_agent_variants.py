"""The agent configs of the results table (config/agents/*.yaml) and every switch they flip reaching its code:
fixed imagination really imagines horizon_cap steps, wo_llm really labels with the hand-written rewards, the TCN's
triplet loss goes down and its features reach the FrontEncoder interface, clip/mae refuse without local weights,
and the graph's nodes get the same switches as ROS parameters."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from robohorizon_nodes.config import ConfigError
from robohorizon_nodes.train.variants import VARIANT_DIR, load_variant, variant_names
from tests.agent_batches import FEAT_SHAPE, make_batch, tiny_config

torch.set_num_threads(1)
TABLE_AGENTS = {"robohorizon", "robohorizon_wo_llm", "robohorizon_wo_key", "mv_mwm", "mwm", "tcn_wm", "clip_wm",
                "mae_wm"}


def test_every_agent_of_the_table_has_a_commented_config_that_loads():
    assert set(variant_names()) == TABLE_AGENTS
    for name in TABLE_AGENTS:
        text = (VARIANT_DIR / f"{name}.yaml").read_text()
        assert text.startswith("# ") and len(text.split("\n# ")) >= 2, f"{name}: say what it changes and why"
        variant = load_variant(name)
        assert variant.description and variant.name == name
        for section in variant.overrides:
            variant.section(section, preset="tiny" if section in ("agent", "train") else None)


@pytest.mark.parametrize("name,section,field,value", [
    ("robohorizon", "recognize", "reward_variant", "staged"),
    ("robohorizon", "agent", "imagination", "key_horizon"),
    ("robohorizon_wo_llm", "recognize", "reward_variant", "manual"),
    ("robohorizon_wo_llm", "agent", "imagination", "key_horizon"),
    ("robohorizon_wo_key", "recognize", "reward_variant", "staged"),
    ("robohorizon_wo_key", "agent", "imagination", "fixed"),
    ("robohorizon_wo_key", "sense", "segments", "fixed_clip"),
    ("mv_mwm", "recognize", "reward_variant", "manual"),
    ("mv_mwm", "agent", "imagination", "fixed"),
    ("mv_mwm", "sense", "masking", "view_random"),
    ("mwm", "sense", "masking", "single_view"),
    ("tcn_wm", "sense", "representation", "tcn"),
    ("clip_wm", "sense", "representation", "pretrained"),
    ("mae_wm", "sense", "pretrained_name", "mae"),
])
def test_agent_config_sets_its_switch_over_any_preset(name, section, field, value):
    preset = "tiny" if section == "agent" else ("cpu" if section == "sense" else None)
    assert getattr(load_variant(name).section(section, preset=preset), field) == value


def test_a_typo_in_an_agent_config_fails_naming_the_file_and_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("description: x\nsections:\n  agent:\n    imagnation: fixed\n")
    with pytest.raises(ConfigError, match=r"bad.yaml.*imagnation"):
        load_variant(str(bad))
    with pytest.raises(ConfigError, match="cannot be set by an agent config"):
        load_variant("mv_mwm", ["sim.resolution=32"])
    assert load_variant("clip_wm", ["sense.pretrained_checkpoint=/x.pt"]).section("sense").pretrained_checkpoint == "/x.pt"


def _imagined_steps(imagination: str, cap: int) -> tuple[int, float]:
    from robohorizon_nodes.act.learner import Learner

    learner = Learner(tiny_config(horizon_cap=cap, imagination=imagination), FEAT_SHAPE, seed=0)
    rolled = []
    real = learner.behavior.imagine

    def recording(*args, **kwargs):
        features, entropies = real(*args, **kwargs)
        rolled.append(features.shape[0] - 1)          # imagined states s_1 .. s_H
        return features, entropies

    learner.behavior.imagine = recording
    metrics = learner.update(make_batch(horizon_len=3))      # key-horizons of 3 steps
    assert len(rolled) == 1
    return rolled[0], metrics["imag_horizon_mean"]


def test_fixed_imagination_really_imagines_horizon_cap_steps_and_key_horizon_stops_at_the_horizon():
    steps, mean = _imagined_steps("fixed", cap=6)
    assert (steps, mean) == (6, 6.0)
    steps, mean = _imagined_steps("key_horizon", cap=6)
    assert steps == 3 and 1.0 <= mean < 3.0


def test_wo_llm_labels_the_run_with_the_hand_written_rewards(tmp_path):
    from robohorizon_nodes.recognize.hand_rewards import manual_reward_source
    from robohorizon_nodes.train.rewards import run_reward_program, with_program_rewards
    from tests.recognize_demos import expert_demos

    demos = list(expert_demos("phone_on_base"))
    recognize_cfg = load_variant("robohorizon_wo_llm").section("recognize")   # what cli/train.py passes
    program = run_reward_program("phone_on_base", demos, tmp_path, recognize_cfg)
    assert program.source == manual_reward_source("phone_on_base")
    assert (tmp_path / "reward_program.py").read_text() == program.source
    labelled = with_program_rewards(demos[0], program, recognize_cfg)
    assert labelled.reward.max() <= 4.0 + 1e-6           # manual scale (3 + exp(-d) on the base), not 5 per stage
    full = run_reward_program("phone_on_base", demos, tmp_path / "full", load_variant("robohorizon").section("recognize"))
    assert with_program_rewards(demos[0], full, recognize_cfg).reward.max() > 10.0


def _frames(resolution: int = 32):
    from robohorizon_nodes.recognize.label import record_gate_demos

    return record_gate_demos("phone_on_base", 1, resolution, seeds=(0,))[0]


def test_tcn_triplet_loss_goes_down_on_a_tiny_batch_of_expert_views():
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.sense.tcn import TimeContrastiveEncoder, sample_triplets, triplet_loss

    cfg = load_section("sense", overrides={"resolution": 32, "width": 32, "stem_channels": [8, 8, 16, 16]})
    episode = _frames(32)
    triplet = [torch.from_numpy(x) for x in sample_triplets([episode.images], 8, cfg.tcn_negative_gap,
                                                            np.random.default_rng(0))]
    torch.manual_seed(0)
    model = TimeContrastiveEncoder(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses = []
    for _ in range(40):
        loss = triplet_loss(model, *triplet, margin=cfg.tcn_margin)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[0] > 0.05 and losses[-1] < 0.5 * losses[0], losses[::8]


def test_tcn_run_dir_gives_features_in_the_front_encoder_interface(tmp_path):
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.data.episode_store import EpisodeStore
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from robohorizon_nodes.sense.representation import make_representation

    store = EpisodeStore(tmp_path / "demos")
    store.append(_frames(32))
    cfg = load_section("sense", overrides={"resolution": 32, "width": 32, "stem_channels": [8, 8, 16, 16],
                                           "representation": "tcn", "steps": 3, "batch_size": 4, "log_every": 1})
    lines = []
    make_representation(cfg, [str(store.root)], ["phone_on_base"], tmp_path / "tcn", printer=lines.append)
    assert any("triplet loss" in line for line in lines)
    encoder = FrontEncoder.from_spec(tmp_path / "tcn")
    assert encoder.feat_shape == (4, 32) and encoder.resolution == 32
    feat = encoder(store.load(0).images[:5, 0])
    assert feat.shape == (5, 4, 32) and np.isfinite(feat).all()


def test_clip_and_mae_refuse_without_local_weights_and_load_a_local_torchscript_file(tmp_path):
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from robohorizon_nodes.sense.representation import make_representation

    for name in ("clip_wm", "mae_wm"):
        cfg = load_variant(name).section("sense")
        with pytest.raises(ValueError, match="cannot be downloaded"):
            make_representation(cfg, [], ["phone_on_base"], tmp_path / name)

    class Tokens(torch.nn.Module):      # stands in for an exported visual tower: 4 patch tokens x 8
        def forward(self, images: torch.Tensor) -> torch.Tensor:
            x = images.float().mean(-1)                                   # (B, H, W)
            return torch.nn.functional.adaptive_avg_pool2d(x[:, None], 2).flatten(1)[:, :, None].repeat(1, 1, 8)

    path = tmp_path / "clip.pt"
    torch.jit.save(torch.jit.script(Tokens()), str(path))
    cfg = load_variant("clip_wm", [f"sense.pretrained_checkpoint={path}"]).section("sense")
    make_representation(cfg, [], ["phone_on_base"], tmp_path / "clip", printer=lambda _: None)
    encoder = FrontEncoder.from_spec(tmp_path / "clip")
    assert encoder.feat_shape == (4, 8)
    frames = np.full((2, cfg.resolution, cfg.resolution, 3), 100, np.uint8)
    np.testing.assert_allclose(encoder(frames), 100.0)


def test_graph_nodes_get_the_agent_configs_switches_as_ros_parameters(tmp_path):
    from robohorizon_nodes.graph.graph_spec import GraphSettings, graph_programs
    from robohorizon_nodes.graph.run_record import resolve_sections

    choices = resolve_sections("tiny", {}, load_variant("mv_mwm").overrides)
    settings = GraphSettings(task="phone_on_base", actors=1, run_dir=tmp_path, mae="random:0", resolution=64,
                             presets={k: c.preset for k, c in choices.items()},
                             section_overrides={k: c.overrides for k, c in choices.items() if c.overrides})
    argv = {p.name: " ".join(p.argv) for p in graph_programs(settings, Path("."))}
    assert "imagination:=fixed" in argv["learner"] and "imagination:=fixed" in argv["actor_0"]
    assert "reward_variant:=manual" in argv["reward_0"]
    plain = resolve_sections("tiny", {}, load_variant("robohorizon").overrides)
    assert plain["agent"].overrides == {} and plain["recognize"].overrides == {}


def test_the_reward_node_config_with_the_manual_variant_generates_the_hand_written_program():
    from robohorizon_nodes.recognize.hand_rewards import manual_reward_source
    from robohorizon_nodes.recognize.service import RewardService
    from tests.recognize_demos import expert_demos, task_spec

    cfg = load_variant("mv_mwm").section("recognize")
    assert dataclasses.asdict(cfg)["reward_variant"] == "manual"
    result = RewardService(cfg).generate(task_spec("phone_on_base"), expert_demos("phone_on_base"))
    assert result.ok and result.program.source == manual_reward_source("phone_on_base")


def test_tcn_triplets_pair_the_same_moment_across_cameras_against_the_same_camera_later():
    from robohorizon_nodes.sense.tcn import sample_triplets

    steps, views = 30, 4
    episode = np.zeros((steps, views, 16, 16, 3), np.uint8)        # pixel (R, G) = (step, camera)
    episode[..., 0] = np.arange(steps)[:, None, None, None]
    episode[..., 1] = np.arange(views)[None, :, None, None]
    anchor, positive, negative = sample_triplets([episode], 200, 10, np.random.default_rng(0))
    step_of, cam_of = (lambda x: x[:, 0, 0, 0].astype(int)), (lambda x: x[:, 0, 0, 1].astype(int))
    assert (step_of(positive) == step_of(anchor)).all() and (cam_of(positive) != cam_of(anchor)).all()
    assert (cam_of(negative) == cam_of(anchor)).all() and (abs(step_of(negative) - step_of(anchor)) >= 10).all()


def test_agent_set_reaches_the_bc_baselines_config():
    """`--agent-set bc.prev_action=false` (the BC ablations) goes through the variant into the built BC agent."""
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.train.agent_kinds import agent_kind

    variant = load_variant("robohorizon", ["bc.prev_action=false", "bc.prev_action_dropout=0.25"])
    cfg = load_section("train", preset="tiny")
    kind = agent_kind("bc")
    learner, policy = kind.build(cfg, kind.config(cfg, bc_overrides=variant.section_overrides("bc")), FEAT_SHAPE, 0.02)
    assert learner.cfg.prev_action is False and learner.cfg.prev_action_dropout == 0.25
    assert policy.cfg.prev_action is False and learner.cfg.schedule_updates == cfg.bc_updates


def test_every_agent_kind_is_a_cli_choice_and_unknown_kinds_are_refused():
    """The CLI lists the kinds without importing torch; this keeps its list and the registry the same."""
    import argparse

    from robohorizon_nodes.cli.train import add_arguments
    from robohorizon_nodes.train.agent_kinds import AGENT_KINDS, agent_kind

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    choices = next(a.choices for a in parser._actions if "--agent" in a.option_strings)
    assert set(choices) == set(AGENT_KINDS)
    with pytest.raises(ValueError, match="agent must be one of"):
        agent_kind("dreamerv3")
