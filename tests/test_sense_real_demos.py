"""Keyframes and KMV-MAE pretraining on real expert demos from the PyBullet simulator."""

import json
import shutil

import numpy as np
import pytest
import torch

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.episode_store import EpisodeStore
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter
from robohorizon_nodes.sense.pretrain import CHECKPOINT, load_pretrained
from robohorizon_nodes.sense.pretrain_data import build_pretrainer
from robohorizon_nodes.sense.report import PretrainReport

torch.set_num_threads(1)

SHORT, LONG = "phone_on_base", "put_item_in_drawer"


@pytest.fixture(scope="module")
def demos():
    """Two expert demos of a short task (2 stages) and one of a long task (4 stages), 64 px."""
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.scene import Scene
    from robohorizon_nodes.sim.tasks.put_item_in_drawer import PutItemInDrawer  # by class: registry may lag

    with Scene(load_section("sim", preset="cpu")) as scene:
        eps = [rollout_expert(scene, SHORT, seed=s) for s in (0, 1)] + [rollout_expert(scene, PutItemInDrawer(), 0)]
    assert eps[-1].task == LONG
    assert all(ep.succeeded for ep in eps)
    return eps


@pytest.fixture(scope="module")
def demo_store(demos, tmp_path_factory):
    store = EpisodeStore(tmp_path_factory.mktemp("demos"))
    for ep in demos:
        store.append(ep)
    return store.root


def test_expert_grasps_and_releases_are_keyframes(demos):
    seg = KeyHorizonSegmenter()
    for ep in demos:
        keyframes = seg.keyframes(ep.joint_vel, ep.gripper_open)
        changes = np.flatnonzero(np.diff(ep.gripper_open)) + 1
        assert len(changes) >= 2  # at least one grasp and one release
        assert set(changes.tolist()) <= set(keyframes), (ep.task, changes, keyframes)
        assert keyframes[-1] == len(ep) - 1


def test_every_completed_stage_has_a_keyframe_nearby(demos):
    seg = KeyHorizonSegmenter()
    for ep in demos:
        keyframes = np.array(seg.keyframes(ep.joint_vel, ep.gripper_open))
        stage_ends = np.flatnonzero(np.diff(ep.stage)) + 1
        assert len(stage_ends) == ep.stage.max() >= 2
        for t in stage_ends:  # a stage ends with a grasp/release or an expert pause (a stop)
            assert np.abs(keyframes - t).min() <= 8, (ep.task, t, keyframes.tolist())


def test_key_horizons_cover_the_whole_demo_in_order(demos):
    seg = KeyHorizonSegmenter()
    for ep in demos:
        _, horizons = seg.segment_episode(ep)
        assert horizons[0].start == 0 and horizons[-1].end == len(ep) - 1
        assert all(a.end == b.start for a, b in zip(horizons[:-1], horizons[1:]))
        assert len({len(h) for h in horizons}) > 1  # lengths really vary


def _cfg(**kw):
    base = dict(stem_channels=[8, 8, 16, 32], width=32, decoder_width=32, encoder_depth=1, decoder_depth=1,
                heads=2, batch_size=4, steps=6, warmup_steps=2, holdout_episodes=1, log_every=2, image_every=3,
                checkpoint_every=3, reward_source="episode")
    base.update(kw)
    return load_section("sense", preset="cpu", overrides=base)


def test_pretraining_resumes_bit_identically_and_writes_its_outputs(demo_store, tmp_path):
    cfg = _cfg()
    tasks = [SHORT]  # 2 demos: one trains, one is held out
    full = build_pretrainer(cfg, [str(demo_store)], tasks, tmp_path / "full")
    straight = [full.train_step()["loss"] for _ in range(5)]

    first = build_pretrainer(cfg, [str(demo_store)], tasks, tmp_path / "resumed")
    head = [first.train_step()["loss"] for _ in range(3)]
    first.save()
    second = build_pretrainer(cfg, [str(demo_store)], tasks, tmp_path / "resumed")
    assert second.restore() and second.step == 3
    tail = [second.train_step()["loss"] for _ in range(2)]
    assert head + tail == straight

    result = second.train(cfg.steps, progress=False, reporter=PretrainReport(second))
    run = tmp_path / "resumed"
    assert (run / CHECKPOINT).is_file() and list((run / "tb").iterdir())
    assert (run / "images" / "step_000006.png").is_file()
    saved = json.loads((run / "eval.json").read_text())
    assert saved["step"] == 6 and np.isfinite(saved["recon_mse"]) and result["held_out_frames"] > 0
    assert list(saved["front_visible_tokens_mse"]) == ["1", "2", "4", "8", "16"]
    baseline = saved["baseline_per_task_mean_image"]
    assert len(baseline["recon_mse_per_view"]) == 4 and baseline["recon_mse"] > 0
    assert json.loads((run / "config.json").read_text())["steps"] == cfg.steps
    model = load_pretrained(run)
    front = torch.from_numpy(np.load(demo_store / "episodes" / "episode_000000.npz")["images"][:5, 0])
    assert model.encode_front(front).shape == (5, cfg.tokens_per_view, cfg.width)


def test_control_batch_fraction_picks_control_batches_at_that_rate(demo_store, tmp_path):
    never = build_pretrainer(_cfg(control_batch_fraction=0.0), [str(demo_store)], [SHORT], tmp_path / "never")
    always = build_pretrainer(_cfg(control_batch_fraction=1.0), [str(demo_store)], [SHORT], tmp_path / "always")
    assert [never.train_step()["control_batch"] for _ in range(3)] == [0.0] * 3
    assert [always.train_step()["control_batch"] for _ in range(3)] == [1.0] * 3
    # evaluation in the control setting scores every held-out frame, one at a time, and reports every view
    result = PretrainReport(always).evaluate(front_only=True)
    assert result["masks"] == "front_only" and len(result["recon_mse_per_view"]) == 4
    assert np.isfinite(result["recon_mse"])


def test_rewards_come_from_the_labels_the_reward_step_wrote_into_the_store(demo_store, tmp_path, capsys):
    """run.sh's order: `robohorizon reward --demos DIR` labels the store, then pretraining trains on those labels;
    before that step, pretraining refuses and says which step to run."""
    from robohorizon_nodes.cli.main import main
    from robohorizon_nodes.recognize.label import gated_offline_program, label_episodes

    store_dir = tmp_path / "demos"
    shutil.copytree(demo_store, store_dir)
    with pytest.raises(ValueError, match=f"run `robohorizon reward --task {SHORT} --demos DIR`"):
        build_pretrainer(_cfg(reward_source="auto"), [str(store_dir)], [SHORT], tmp_path / "run")
    assert main(["reward", "--task", SHORT, "--demos", str(store_dir), "--no-progress"]) == 0
    assert f"labels: rewards and stages of 2 {SHORT} episode(s) written into {store_dir}" in capsys.readouterr().out
    trainer = build_pretrainer(_cfg(reward_source="auto"), [str(store_dir)], [SHORT], tmp_path / "run")
    assert "store reward labels" in trainer.reward_source_used
    stored = EpisodeStore(store_dir, create=False).episodes_of(SHORT, with_images=False)
    expected = label_episodes(stored, gated_offline_program(SHORT, demos=stored))
    for ep, (reward, stage) in zip(stored, expected):
        assert np.array_equal(ep.reward, reward) and np.array_equal(ep.stage, stage)
    rewards = trainer.train_data.rewards[0]
    assert np.array_equal(rewards, expected[0][0]) and rewards[-1] > rewards[0]  # grows over an expert demo


@pytest.mark.parametrize("ablation", ["mvmae", "mwm", "fixed_clip"])
def test_ablation_presets_train_with_the_same_code(ablation, demo_store, tmp_path):
    from robohorizon_nodes.config import read_yaml
    from robohorizon_nodes.config import CONFIG_DIR

    switches = read_yaml(CONFIG_DIR / "sense.yaml")["presets"][ablation]
    cfg = _cfg(**switches)
    trainer = build_pretrainer(cfg, [str(demo_store)], [SHORT], tmp_path / ablation)
    losses = [trainer.train_step()["loss"] for _ in range(2)]
    assert all(np.isfinite(losses))
    report = PretrainReport(trainer)
    assert report.write_grid(tmp_path / ablation / "grid.png").is_file()
    assert np.isfinite(report.evaluate()["recon_mse"])


DEVICES = ["cpu"] + [f"cuda:{i}" for i in range(torch.cuda.device_count())]


@pytest.mark.parametrize("spec", DEVICES)
def test_pretraining_runs_on_its_device_and_the_encoder_loads_on_the_cpu(spec, demo_store, tmp_path):
    device = torch.device(spec)
    trainer = build_pretrainer(_cfg(device=spec), [str(demo_store)], [SHORT], tmp_path / "run")
    assert trainer.device == device
    misplaced = [n for n, t in [*trainer.model.named_parameters(), *trainer.model.named_buffers()]
                 if t.device != device]
    assert misplaced == [], misplaced
    result = trainer.train(6, progress=False, reporter=PretrainReport(trainer))   # evaluation + grid on the device
    assert np.isfinite(result["recon_mse"]) and (tmp_path / "run" / "images" / "step_000003.png").is_file()
    for state in trainer.optimiser.state.values():
        assert all(v.device == device for v in state.values() if torch.is_tensor(v) and v.dim() > 0)
    model = load_pretrained(tmp_path / "run")
    assert all(p.device.type == "cpu" for p in model.parameters())
    front = torch.from_numpy(np.load(demo_store / "episodes" / "episode_000000.npz")["images"][:3, 0])
    with torch.no_grad():
        trained = trainer.model.eval().encode_front(front).cpu()
    torch.testing.assert_close(model.encode_front(front), trained, rtol=1e-4, atol=1e-5)
    again = build_pretrainer(_cfg(device="cpu"), [str(demo_store)], [SHORT], tmp_path / "run")
    assert again.restore() and again.step == 6          # a checkpoint from any device resumes on the CPU
    assert np.isfinite(again.train_step()["loss"])
