"""agent.mae_online (MV-MWM keeps training its MAE during RL): the learner steps the KMV-MAE on the batch's frames,
encodes the front view with it without the world model's gradient, checkpoints it, and exports its encoder."""

import copy
from pathlib import Path

import numpy as np
import pytest
import torch

from robohorizon_nodes.act.learner import Learner
from robohorizon_nodes.act.policy import Policy
from robohorizon_nodes.config import ConfigError, load_section
from robohorizon_nodes.sense.kmv_mae import KMVMAE
from robohorizon_nodes.sense.online_mae import batch_clips
from tests.agent_batches import FEAT_SHAPE, make_batch, tiny_config

torch.set_num_threads(1)
RES = 32  # 2 x 2 tokens per view: FEAT_SHAPE's 4 tokens of width 8
LOSSES = ("wm_loss", "feat_loss", "reward_loss", "kl", "actor_loss", "critic_loss", "bc_loss", "mae_loss")


def tiny_mae(seed: int = 0) -> KMVMAE:
    torch.manual_seed(seed)
    cfg = load_section("sense", preset="cpu", overrides=dict(
        resolution=RES, stem_channels=(4, 4, 8, 8), width=FEAT_SHAPE[1], decoder_width=16, encoder_depth=1,
        decoder_depth=1, heads=2, frames=3))
    return KMVMAE(cfg)


def online_config(**overrides):
    return tiny_config(**{"mae_online": True, "mae_lr": 1e-3, "mae_batch_size": 8, **overrides})


def frames_batch(seed: int = 0, **kw) -> dict:
    """make_batch's layout with uint8 ``front`` / ``frames`` (smooth per-sequence colour ramps) instead of feat."""
    batch = make_batch(seed=seed, **kw)
    b, t = batch["reward"].shape
    rng = np.random.default_rng(seed)
    ramp = np.linspace(0, 1, RES, dtype=np.float32)
    base = rng.uniform(40, 200, size=(b, 1, 4, 1, 1, 3)).astype(np.float32)
    step = np.arange(t, dtype=np.float32)[None, :, None, None, None, None]
    frames = base + 40 * ramp[None, None, None, :, None, None] * np.cos(0.3 * step + base / 50) \
        + 30 * ramp[None, None, None, None, :, None]
    batch["frames"] = np.clip(frames, 0, 255).astype(np.uint8)
    batch["front"] = batch["frames"][:, :, 0].copy()
    del batch["feat"]
    return batch


def _mae_params(learner) -> list[torch.Tensor]:
    return [p.detach().clone() for p in learner.online_mae.model.parameters()]


def test_an_online_update_changes_the_mae_and_lowers_its_loss_on_a_fixed_batch():
    learner = Learner(online_config(), FEAT_SHAPE, seed=0, mae=tiny_mae())
    batch = frames_batch()
    # a fixed evaluation: the same clips and the same mask before and after
    images, rewards = batch_clips(batch["frames"], batch["reward"], batch["horizon_id"], batch["is_first"], 16, 3,
                                  False, np.random.default_rng(5))
    images, rewards = torch.from_numpy(images), torch.from_numpy(rewards)
    model = learner.online_mae.model
    keep = model.masker(16, 3, 4, model.tokens, generator=torch.Generator().manual_seed(1))

    def eval_loss():
        with torch.no_grad():
            return float(model(images, rewards, keep=keep)["loss"])

    before_params, before_loss = _mae_params(learner), eval_loss()
    metrics = learner.update(batch)
    assert metrics["mae_updates"] == 1 and np.isfinite(metrics["mae_loss"])
    assert any(not torch.equal(a, b) for a, b in zip(before_params, _mae_params(learner)))
    for _ in range(19):
        learner.update(batch)
    assert eval_loss() < 0.9 * before_loss, (before_loss, eval_loss())   # measured 0.38 (seeds 0-3: 0.13-0.83)


def test_the_world_model_gradient_never_reaches_the_mae(monkeypatch):
    """MV-MWM stops the world model's gradient into its features: with the MAE's own step patched out, an update
    leaves every MAE parameter without a gradient and unchanged."""
    learner = Learner(online_config(), FEAT_SHAPE, seed=0, mae=tiny_mae())
    monkeypatch.setattr(learner.online_mae, "update", lambda *a: {})
    before = _mae_params(learner)
    metrics = learner.update(frames_batch())
    assert metrics["skipped_updates"] == 0
    assert all(p.grad is None for p in learner.online_mae.model.parameters())
    assert all(torch.equal(a, b) for a, b in zip(before, _mae_params(learner)))


def test_online_checkpoint_resume_is_bit_identical(tmp_path):
    cfg = online_config(slow_target_every=3)
    batches = [frames_batch(seed=i) for i in range(5)]
    learner = Learner(cfg, FEAT_SHAPE, seed=0, mae=tiny_mae())
    for batch in batches[:2]:
        learner.update(batch)
    learner.save(tmp_path / "ckpt.pt")
    expected = [[learner.update(b)[k] for k in LOSSES] for b in batches[2:]]
    expected_mae = _mae_params(learner)
    resumed = Learner.load(tmp_path / "ckpt.pt")
    assert resumed.online_mae.updates == 2
    assert [[resumed.update(b)[k] for k in LOSSES] for b in batches[2:]] == expected
    assert all(torch.equal(a, b) for a, b in zip(expected_mae, _mae_params(resumed)))


def test_the_exported_policy_encodes_with_the_updated_mae():
    pretrained = tiny_mae()
    learner = Learner(online_config(), FEAT_SHAPE, seed=0, mae=copy.deepcopy(pretrained))
    for i in range(3):
        learner.update(frames_batch(seed=i))
    bundle = learner.export_policy()
    policy = Policy(learner.cfg, FEAT_SHAPE, max_delta_m=0.02, mae_cfg=bundle["mae_config"] and pretrained.cfg)
    policy.load_weights(bundle)
    front = frames_batch(seed=9)["front"][0]                                   # (T, H, W, 3)
    expected = learner.online_mae.encode_front(front[None])[0].numpy()
    np.testing.assert_array_equal(policy.front_encoder(front), expected)
    with torch.no_grad():
        stale = pretrained.encode_front(torch.from_numpy(front)).numpy()
    assert np.abs(policy.front_encoder(front) - stale).max() > 1e-4          # not the pretrained weights
    assert not any(k.startswith("mae.decoder") for k in torch.load(
        __import__("io").BytesIO(bundle["weights"]), weights_only=True))      # the encoder only
    action = policy.act(policy.front_encoder(front[:1])[0], explore=False)
    assert action.shape == (4,) and np.isfinite(action).all()


def test_the_policy_holds_the_mae_front_encoder_alone_and_refuses_to_reconstruct():
    """The policy encodes and never reconstructs: none of the decoder's parameters or buffers are built, the
    encoder's are all there, and the model's forward (the reconstruction) says why it cannot run."""
    from robohorizon_nodes.sense.kmv_mae import DECODER_MODULES, FRONT_ENCODER_MODULES  # noqa: PLC0415

    pretrained = tiny_mae()
    learner = Learner(online_config(), FEAT_SHAPE, seed=0, mae=copy.deepcopy(pretrained))
    policy = Policy(learner.cfg, FEAT_SHAPE, max_delta_m=0.02, mae_cfg=pretrained.cfg)
    policy.load_weights(learner.export_policy())
    mae = policy.nets["mae"]
    held = {k.split(".", 1)[0] for k in mae.state_dict()}
    assert held == set(FRONT_ENCODER_MODULES)
    assert not any(hasattr(mae, name) for name in DECODER_MODULES)
    front_params = sum(p.numel() for n, p in pretrained.named_parameters() if n.split(".")[0] in held)
    assert sum(p.numel() for p in mae.parameters()) == front_params < sum(p.numel() for p in pretrained.parameters())
    with pytest.raises(RuntimeError, match="front encoder only"):
        mae(frames_batch(seed=0)["frames"][:1, :3])


def test_with_mae_online_off_the_mae_is_never_trained_and_not_exported():
    from robohorizon_nodes.train.agent_kinds import agent_kind

    mae = tiny_mae()
    before = [p.detach().clone() for p in mae.parameters()]
    train_cfg = load_section("train", preset="tiny")
    kind = agent_kind("dreamer")
    learner, policy = kind.build(train_cfg, kind.config(train_cfg), FEAT_SHAPE, 0.02, mae=mae)
    assert learner.online_mae is None and policy.front_encoder is None
    for i in range(3):
        learner.update(make_batch(seed=i))
    assert all(torch.equal(a, b) for a, b in zip(before, mae.parameters()))
    assert not any(k.startswith("mae.") for k in learner.policy_state_dict())
    assert "mae_config" not in learner.export_policy()


def test_online_needs_the_mae_and_frames_and_off_refuses_one():
    with pytest.raises(ValueError, match="mae_online"):
        Learner(online_config(), FEAT_SHAPE, seed=0)
    with pytest.raises(ValueError, match="mae_online is false"):
        Learner(tiny_config(), FEAT_SHAPE, seed=0, mae=tiny_mae())
    learner = Learner(online_config(), FEAT_SHAPE, seed=0, mae=tiny_mae())
    with pytest.raises(ValueError, match="'front'"):
        learner.update(make_batch())                    # a cached-feature batch
    with pytest.raises(ValueError, match="mae_cfg"):
        Policy(online_config(), FEAT_SHAPE, 0.02)


def test_batch_clips_stay_inside_one_key_horizon_of_one_episode():
    b, t = 3, 12
    horizon_id = np.repeat(np.arange(4), 3)[None].repeat(b, 0)        # horizons of 3 steps: 0 0 0 1 1 1 ...
    is_first = np.zeros((b, t), bool)
    is_first[:, 0] = is_first[:, 7] = True                            # a second episode from step 7
    step_index = np.broadcast_to(np.arange(t, dtype=np.float32)[None], (b, t))
    frames = np.broadcast_to(np.arange(t, dtype=np.uint8)[None, :, None, None, None, None], (b, t, 1, 2, 2, 3))
    images, rewards = batch_clips(frames, step_index, horizon_id, is_first, 200, 3, False, np.random.default_rng(0))
    steps = images[:, :, 0, 0, 0, 0].astype(int)
    np.testing.assert_array_equal(steps, rewards.astype(int))
    for clip in steps:
        assert (np.diff(clip) >= 0).all()
        episode = clip >= 7
        assert episode.all() or not episode.any(), clip                 # never across is_first
        # within one horizon, plus the keyframe that closes it
        assert clip[-1] - clip[0] <= 3
    assert {tuple(c) for c in steps} >= {(0, 1, 3), (3, 4, 6)}        # the closing keyframe is included


def test_the_graph_runs_the_paper_preset_with_frames_to_the_learner_and_its_mae(tmp_path):
    """The paper preset trains the KMV-MAE online: in the graph the replay serves frames (and proprioception when the
    agent reads it) and the learner gets the pretrained MAE to keep training; the cpu preset neither."""
    from robohorizon_nodes.graph.graph_spec import GraphSettings, graph_programs
    from robohorizon_nodes.graph.run_record import resolve_sections

    root = Path(__file__).resolve().parents[1]

    def argv(preset, **agent):
        presets = {name: choice.preset for name, choice in resolve_sections(preset).items()}
        settings = GraphSettings(task="phone_on_base", actors=1, run_dir=tmp_path / preset, presets=presets,
                                 mae=tmp_path / "mae", resolution=64, only=("replay", "learner"),
                                 section_overrides={"agent": agent} if agent else {})
        return {p.name: p.argv for p in graph_programs(settings, root)}

    paper = argv("paper")
    assert "serve_frames:=true" in paper["replay"] and f"mae_run:={tmp_path / 'mae'}" in paper["learner"]
    # 48 x 50 steps of five 64 px images (the encoder's resolution, not the preset's 96) are 147 MB: 3 parts of 16
    assert "sample_parts:=3" in paper["learner"]
    cpu = argv("cpu")
    assert "serve_frames:=false" in cpu["replay"] and not any(a.startswith("mae_run:=") for a in cpu["learner"])
    assert "serve_proprio:=true" in argv("cpu", proprio=True)["replay"]


def test_the_one_process_loop_acts_with_the_encoder_the_learner_trains(tmp_path):
    """TrainLoop with a real env (16 px): online episodes enter a frames replay, updates step the MAE, and the
    collector encodes with the policy's copy of the updated encoder (synced every update)."""
    from robohorizon_nodes.data.replay import Replay
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter
    from robohorizon_nodes.sim.env import RoboHorizonEnv
    from robohorizon_nodes.train.collect import Collector
    from robohorizon_nodes.train.loop import TrainLoop
    from robohorizon_nodes.train.metrics import MetricsLog

    torch.manual_seed(0)
    mae = KMVMAE(load_section("sense", preset="cpu", overrides=dict(
        resolution=16, stem_channels=(4, 4, 8, 8), width=8, decoder_width=16, encoder_depth=1, decoder_depth=1,
        heads=2, frames=3)))
    cfg = online_config(batch_size=2, seq_len=6)
    learner = Learner(cfg, (1, 8), seed=0, mae=copy.deepcopy(mae))
    policy = Policy(cfg, (1, 8), max_delta_m=0.02, mae_cfg=mae.cfg)
    replay_cfg = load_section("replay", preset="paper", overrides={"resolution": 16, "verify_on_open": False})
    replay = Replay(tmp_path / "replay", replay_cfg, FrontEncoder(copy.deepcopy(mae)), KeyHorizonSegmenter(), 0.02,
                    serve_frames=True)
    env = RoboHorizonEnv("phone_on_base", load_section("sim", preset="cpu", overrides={"resolution": 16}))
    metrics = MetricsLog(tmp_path)
    try:
        collector = Collector(env, policy.front_encoder, policy, max_steps=6)
        loop = TrainLoop(load_section("train", preset="tiny"), tmp_path, collector, learner, policy, replay, metrics,
                         printer=lambda s: None, batch_shape=(2, 6))
        loop.sync_policy()
        while loop.state.episodes < 2:
            loop.env_step()
        for _ in range(2):
            out = loop.update(demo_only=False)
        assert out["mae_updates"] == 2
        frame = replay.sample(clean=True, batch_size=1, seq_len=1)["front"][0]
        np.testing.assert_array_equal(collector.encoder(frame), learner.online_mae.encode_front(frame[None])[0])
        with torch.no_grad():
            stale = mae.encode_front(torch.from_numpy(frame)).numpy()
        assert np.abs(collector.encoder(frame) - stale).max() > 1e-5
    finally:
        metrics.close()
        env.close()


def test_a_saved_online_run_evaluates_on_the_encoder_it_trained(tmp_path):
    """robohorizon eval's path (results/run_eval.py): the checkpoint's policy carries the MAE the learner trained,
    and the run's collector encodes with it, not with the frozen encoder the run started from."""
    from robohorizon_nodes.recognize.contract import RewardProgram
    from robohorizon_nodes.results.run_eval import load_policy
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from robohorizon_nodes.train.run_collector import open_collector

    pretrained = tiny_mae()
    learner = Learner(online_config(), FEAT_SHAPE, seed=0, mae=copy.deepcopy(pretrained))
    for seed in range(3):
        learner.update(frames_batch(seed=seed))
    learner.save(tmp_path / "learner.pt")
    policy, updates = load_policy(tmp_path / "learner.pt", "dreamer", FEAT_SHAPE, 0.02)
    assert updates == 3 and policy.front_encoder is not None
    program = RewardProgram("def reward(obs):\n    return 0.0\n")
    collector = open_collector("phone_on_base", load_section("sim", preset="cpu"), FrontEncoder(pretrained), policy,
                               program, load_section("recognize"), max_steps=2)
    try:
        assert collector.env.scene.cfg.resolution == RES        # rendered at the encoder's resolution
        front = frames_batch()["front"][0, :1]
        trained = learner.online_mae.encode_front(front[None])[0].numpy()
        np.testing.assert_allclose(collector.encoder(front), trained, rtol=1e-5, atol=1e-6)
        assert np.abs(FrontEncoder(pretrained)(front) - trained).max() > 1e-4   # the frozen one differs
    finally:
        collector.env.close()


def test_graph_mode_refuses_a_frames_batch_the_replay_could_never_send_before_any_work(tmp_path, capsys):
    """The paper preset in the graph asks for its ~330 MB frame batches in parts (graph/split_sampler.py); a single
    sequence over replay.max_message_bytes (500 steps of four views and the front at 96 px, 69 MB) could never be
    sent: said at once, before demos are made, with the ways out."""
    from robohorizon_nodes.cli.main import main

    out = tmp_path / "run"   # no demos there: a check that let the batch through ends on them, not in training
    assert main(["train", "--task", "phone_on_base", "--preset", "paper", "--out", str(out),
                 "--demos", str(tmp_path / "no_demos"), "--agent-set", "agent.seq_len=500"]) == 2
    err = capsys.readouterr().err
    assert "agent.mae_online in the graph" in err and "max_message_bytes" in err and "--in-process" in err, err
    assert not (out / "demos").exists()


def test_the_graph_learner_reads_the_pretrained_mae_only_for_a_fresh_run(tmp_path):
    """LearnerCycle(load_mae=...): a fresh run reads the pretrained KMV-MAE once, at construction, and trains it;
    a run resumed from its learner.pt keeps the MAE its checkpoint holds and never reads the pretrained one."""
    from robohorizon_nodes.graph.learner_cycle import LearnerCycle
    from tests.test_learner_cycle import FakeReplay, configs

    _, train_cfg = configs(pretrain_updates=1)
    agent = online_config()
    loads = []

    def load_mae():
        loads.append(1)
        return tiny_mae()

    cycle = LearnerCycle(agent, train_cfg, tmp_path, FakeReplay(), lambda b, v: None, load_mae=load_mae)
    assert loads == [1]
    cycle.update(frames_batch())
    trained = [p.detach().clone() for p in cycle.learner.online_mae.model.parameters()]
    cycle.close()
    resumed = LearnerCycle(agent, train_cfg, tmp_path, FakeReplay(), lambda b, v: None, load_mae=load_mae)
    assert loads == [1], "a resumed learner read the pretrained MAE again"
    assert resumed.learner is not None and resumed.calls == 1
    for a, b in zip(trained, resumed.learner.online_mae.model.parameters()):
        torch.testing.assert_close(a, b.detach())
    with pytest.raises(ValueError, match="load_mae"):
        LearnerCycle(agent, train_cfg, tmp_path / "other", FakeReplay(), lambda b, v: None)
