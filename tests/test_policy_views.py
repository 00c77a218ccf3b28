"""``train.policy_views``: a policy that reads more cameras than the front one. Each camera is encoded alone by the
frozen KMV-MAE and the token rows are stacked in the configured order, in the encoder, in the replay's cached
features (augmented copies included), in each control step, in a re-evaluated run, and in the graph (replay_node
and actor_node take ``policy_views``; the launcher passes ``train.policy_views`` to both); what cannot carry it (an
encoder trained online, a front-only representation) refuses it by name.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import robohorizon_nodes.data.replay_config  # noqa: F401  (registers the "replay" section)
from robohorizon_nodes.act.control_step import encode_step
from robohorizon_nodes.config import ConfigError, load_section
from robohorizon_nodes.data.episode import VIEW_NAMES, EpisodeBuilder
from robohorizon_nodes.data.replay import Replay
from robohorizon_nodes.sense.front_encoder import FrontEncoder
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter

REPO = Path(__file__).resolve().parent.parent
TASK = "phone_on_base"
WRIST = VIEW_NAMES.index("wrist")
torch.set_num_threads(1)


def images(n, seed, res=64):
    return np.random.default_rng(seed).integers(0, 256, (n, res, res, 3)).astype(np.uint8)


def test_each_camera_is_encoded_alone_and_the_token_rows_stack_in_the_configured_order():
    front, wrist = images(3, 0), images(3, 1)
    alone = FrontEncoder.from_spec("random:0")
    both = FrontEncoder.from_spec("random:0", views=("front", "wrist"))
    swapped = FrontEncoder.from_spec("random:0", views=("wrist", "front"))
    n, d = alone.feat_shape
    assert both.feat_shape == swapped.feat_shape == (2 * n, d)
    with torch.inference_mode():
        wrist_alone = both.model.encode_view(torch.from_numpy(wrist), WRIST).numpy()
    feat = both.encode_views([front, wrist])
    assert feat.shape == (3, 2 * n, d)
    np.testing.assert_allclose(feat[:, :n], alone(front), rtol=0, atol=1e-6)
    np.testing.assert_allclose(feat[:, n:], wrist_alone, rtol=0, atol=1e-6)
    # the wrist camera's own view embedding: its images encoded as if from the front give other tokens
    assert np.abs(feat[:, n:] - alone(wrist)).max() > 1e-3
    feat_swapped = swapped.encode_views([wrist, front])
    np.testing.assert_allclose(feat_swapped[:, :n], feat[:, n:], rtol=0, atol=1e-6)
    np.testing.assert_allclose(feat_swapped[:, n:], feat[:, :n], rtol=0, atol=1e-6)


def test_an_encoder_of_several_cameras_refuses_front_only_calls_and_mismatched_inputs():
    both = FrontEncoder.from_spec("random:0", views=("front", "wrist"))
    with pytest.raises(ValueError, match="call encode_views"):
        both(images(2, 0))
    with pytest.raises(ValueError, match="1 image arrays for the views"):
        both.encode_views([images(2, 0)])
    with pytest.raises(ValueError, match="3 wrist images against 2 front"):
        both.encode_views([images(2, 0), images(3, 1)])
    with pytest.raises(ValueError, match=r"encoder input \(wrist\): expected uint8 \(N, 64, 64, 3\)"):
        both.encode_views([images(2, 0), images(2, 1, res=32)])
    for bad in (("front", "front"), ("front", "top"), ()):
        with pytest.raises(ValueError, match="policy_views: expected distinct camera names"):
            FrontEncoder.from_spec("random:0", views=bad)


def test_a_front_only_representation_refuses_other_cameras():
    class FrontOnly(torch.nn.Module):          # the interface of TCN and the pretrained encoders: no encode_view
        tokens, width, cfg = 1, 4, load_section("sense", preset="cpu")

        def encode_front(self, x, grad=False):
            return torch.zeros(len(x), 1, 4)

    assert FrontEncoder(FrontOnly()).feat_shape == (1, 4)
    with pytest.raises(ValueError, match="FrontOnly representation .* encodes the front camera only"):
        FrontEncoder(FrontOnly(), views=("front", "wrist"))


def test_one_control_step_reads_every_policy_camera_and_names_a_missing_one():
    both = FrontEncoder.from_spec("random:0", views=("front", "wrist"))
    front, wrist = images(1, 2)[0], images(1, 3)[0]
    feat = encode_step(both, {"front": front, "wrist": wrist, "left_shoulder": images(1, 4)[0]})
    np.testing.assert_allclose(feat, both.encode_views([front[None], wrist[None]])[0], rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match=r"the policy reads \['front', 'wrist'\]; the observation has no \['wrist'\]"):
        encode_step(both, {"front": front})
    alone = FrontEncoder.from_spec("random:0")
    np.testing.assert_allclose(encode_step(alone, {"front": front}), alone(front[None])[0], rtol=0, atol=1e-6)


class TwoViewEncoder:
    """(n, H, W, 3) per view -> (n, 2, 1): token k is the mean pixel of view k's image."""
    views = ("front", "wrist")

    def encode_views(self, images_by_view):
        return np.stack([im.reshape(len(im), -1).mean(-1) for im in images_by_view], axis=1)[..., None].astype(
            np.float32)


def test_the_replay_caches_every_policy_camera_clean_and_augmented_with_its_own_draws(tmp_path):
    res, steps = 16, 6
    b = EpisodeBuilder(TASK, 0, ("x",))
    for t in range(steps):
        frame = np.zeros((4, res, res, 3), np.uint8)
        frame[0], frame[WRIST] = 10 + t, 200 - t                      # front and wrist told apart by value
        frame[WRIST, : res // 2] = 100                               # the wrist image is not flat: shifts show
        b.add(images=frame, joint_pos=np.zeros(9), joint_vel=np.ones(9), gripper_open=1.0,
              gripper_opening_m=0.04, state=[0.0], action=[0.0, 0.0, 0.0, 1.0], reward=0.0)
    episode = b.build()
    cfg = load_section("replay", preset="cpu", overrides=dict(resolution=res, stored_views=["front"],
                                                               augmented_copies=3, seq_len=4, batch_size=2))
    replay = Replay(tmp_path / "r", cfg, TwoViewEncoder(), KeyHorizonSegmenter.from_config(load_section("sense")),
                    0.02)
    feat = replay.encode(episode, "ep0").astype(np.float32)
    assert feat.shape == (4, steps, 2, 1)
    np.testing.assert_allclose(feat[0, :, 0, 0], episode.images[:, 0].reshape(steps, -1).mean(-1), atol=0.1)
    np.testing.assert_allclose(feat[0, :, 1, 0], episode.images[:, WRIST].reshape(steps, -1).mean(-1), atol=0.1)
    # augmented copies of the wrist are the wrist's images shifted and jittered, not the front's
    assert np.all(np.abs(feat[1:, :, 1, 0] - 150) < 60) and np.all(feat[1:, :, 0, 0] < 40)
    assert len({round(float(v), 2) for v in feat[1:, :, 1, 0].ravel()}) > 3
    no_wrist = EpisodeBuilder(TASK, 1, ("x",), view_names=("front",))
    no_wrist.add(images=np.zeros((1, res, res, 3), np.uint8), joint_pos=np.zeros(9), joint_vel=np.ones(9),
                 gripper_open=1.0, gripper_opening_m=0.04, state=[0.0], action=[0.0, 0.0, 0.0, 1.0], reward=0.0)
    with pytest.raises(ValueError, match=r"lacks \['wrist'\], which the policy reads"):
        replay.encode(no_wrist.build(), "ep1")


def test_a_replay_reopens_only_for_the_cameras_it_caches_and_read_only_for_any(tmp_path):
    """Two camera sets of one token count give features of one shape: the manifest's layout tells them apart."""
    class FrontLeft(TwoViewEncoder):
        views = ("front", "left_shoulder")

    class FrontOnly:
        def __call__(self, images):
            return np.zeros((len(images), 2, 1), np.float32)

    cfg = load_section("replay", preset="cpu", overrides=dict(resolution=16, stored_views=["front"]))
    segmenter = KeyHorizonSegmenter.from_config(load_section("sense"))
    root = tmp_path / "r"
    Replay(root, cfg, TwoViewEncoder(), segmenter, 0.02)
    assert json.loads((root / "manifest.json").read_text())["layout"]["policy_views"] == ["front", "wrist"]
    for other in (FrontLeft(), FrontOnly()):
        with pytest.raises(ValueError, match=r"another replay layout; differing: policy_views=\['front', 'wrist'\]"):
            Replay(root, cfg, other, segmenter, 0.02)
    assert len(Replay(root, cfg, None, segmenter, 0.02)) == 0           # read-only: whatever cameras it holds
    Replay(root, cfg, TwoViewEncoder(), segmenter, 0.02)                 # the same cameras reopen it
    Replay(tmp_path / "front", cfg, FrontOnly(), segmenter, 0.02)         # the front alone adds nothing to the layout
    assert "policy_views" not in json.loads((tmp_path / "front" / "manifest.json").read_text())["layout"]
    # a layout without cameras may be a replay older than the record: the refusal says how to name them
    with pytest.raises(ValueError, match=r"differing: policy_views=None \(asked \['front', 'wrist'\]\): .*add "
                                         r"\"policy_views\": \["):
        Replay(tmp_path / "front", cfg, TwoViewEncoder(), segmenter, 0.02)
    manifest = json.loads((tmp_path / "front" / "manifest.json").read_text())
    manifest["layout"]["policy_views"] = ["front", "wrist"]
    (tmp_path / "front" / "manifest.json").write_text(json.dumps(manifest))
    Replay(tmp_path / "front", cfg, TwoViewEncoder(), segmenter, 0.02)  # named as the refusal says: it reopens


def test_the_train_config_checks_camera_names_and_keeps_the_papers_front_camera_by_default():
    assert load_section("train", preset="cpu").policy_views == ("front",)      # the paper's front camera
    assert load_section("train", overrides={"policy_views": ["front", "wrist"]}).policy_views == ("front", "wrist")
    with pytest.raises((ConfigError, ValueError), match="policy_views"):
        load_section("train", overrides={"policy_views": ["front", "gripper_cam"]})


def test_the_graph_launcher_gives_the_replay_and_every_actor_the_runs_cameras(tmp_path):
    from robohorizon_nodes.graph.graph_spec import GraphSettings, graph_programs
    from robohorizon_nodes.graph.run_record import resolve_sections

    def views_of(train_overrides):
        choices = resolve_sections("cpu", train_overrides | {"graph_eval": True})
        settings = GraphSettings(task=TASK, actors=2, run_dir=tmp_path, mae="random:0", resolution=64,
                                 presets={k: c.preset for k, c in choices.items()},
                                 section_overrides={k: c.overrides for k, c in choices.items() if c.overrides})
        return {p.name: [a for a in p.argv if a.startswith("policy_views:=")]
                for p in graph_programs(settings, REPO) if p.name.startswith(("replay", "actor"))}

    both = views_of({"policy_views": ["front", "wrist"]})
    assert set(both) == {"replay", "actor_0", "actor_1", "actor_eval"}
    assert all(v == ["policy_views:=[front,wrist]"] for v in both.values()), both
    assert all(v == ["policy_views:=[front]"] for v in views_of({}).values())


def test_an_actor_or_replay_node_refuses_other_cameras_for_an_encoder_trained_online(ros, tmp_path):
    from robohorizon_nodes.nodes.actor_node import ActorNode
    from robohorizon_nodes.nodes.replay_node import ReplayNode
    from tests.graph_fixtures import params

    with pytest.raises(ConfigError, match=r"actor_node: policy_views \['front', 'wrist'\]: an encoder trained online"):
        ActorNode(context=ros.context, parameter_overrides=params(
            mae_run="random:0", run_dir=str(tmp_path / "a"), preset="tiny", mae_online=True,
            policy_views=["front", "wrist"]))
    with pytest.raises(ConfigError, match=r"replay_node: policy_views \['front', 'wrist'\]: an encoder trained online"):
        ReplayNode(context=ros.context, parameter_overrides=params(
            root=str(tmp_path / "r"), mae_run="random:0", serve_frames=True, policy_views=["front", "wrist"]))
    with pytest.raises(ConfigError, match="replay_node: policy_views: expected distinct camera names"):
        ReplayNode(context=ros.context, parameter_overrides=params(
            root=str(tmp_path / "r"), mae_run="random:0", policy_views=["front", "gripper_cam"]))


def test_the_graph_caches_serves_and_acts_on_every_policy_camera(ros, tmp_path):
    """replay_node + learner_node + one pair in one process, all on [front, wrist]: the actor's policy and the
    learner's agent are built for the stacked tokens, the actor loads the learner's weights, and an online episode's
    cached clean features are the two-camera encoder's features of its own stored frames."""
    from tests.graph_fixtures import make_learner, make_pair, make_replay

    views = ["front", "wrist"]
    n, d = FrontEncoder.from_spec("random:0").feat_shape
    replay_node = make_replay(ros, tmp_path, demos=1, policy_views=views, stored_views=views)
    replay = replay_node.replay
    assert replay_node.encoder.views == tuple(views)
    learner = make_learner(ros, tmp_path)
    _, _, actor = make_pair(ros, 0, tmp_path, policy_views=views)
    assert actor.policy.feat_shape == (2 * n, d) and actor.cycle.encoder.views == tuple(views)
    ros.spin_until(lambda: actor.weights.version >= 2 and any(e["pool"] == "online" for e in replay.episodes),
                   timeout_s=600, what="an online episode in the replay and the learner's second version at the actor")
    assert tuple(learner.cycle.learner.feat_shape) == (2 * n, d)
    assert replay.feat_shape == (2 * n, d)
    entry = next(e for e in replay.episodes if e["pool"] == "online")
    frames = np.asarray(replay.storage.load_frames(entry))           # (T, 2, H, W, 3): front, wrist
    cached = np.asarray(replay.storage.load_feat(entry)[0], np.float32)
    expected = FrontEncoder.from_spec("random:0", views=views).encode_views([frames[:, 0], frames[:, 1]])
    # float16 storage: measured max |diff| 9.8e-4 on an expert demo (features up to |3.6|, float16's half step there)
    np.testing.assert_allclose(cached, expected, rtol=0, atol=2e-2)
    assert not np.allclose(cached[:, n:], cached[:, :n], atol=1e-2)     # the wrist half is not the front again


@pytest.mark.parametrize("mode", [["--in-process"], []], ids=["in-process", "graph"])
def test_an_encoder_trained_online_refuses_other_cameras(demo_store, tmp_path, mode):
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(REPO))
    done = subprocess.run([sys.executable, "-m", "robohorizon_nodes.cli.main", "train", *mode, "--task", TASK,
                           "--preset", "tiny", "--mae", "random:0", "--demos", str(demo_store), "--out",
                           str(tmp_path / "o"), "--set", "policy_views=[front, wrist]",
                           "--agent-set", "agent.mae_online=true", "--agent-set", "replay.stored_views=[front, "
                           "left_shoulder, right_shoulder, wrist]"], capture_output=True, text=True, env=env,
                          cwd=REPO, timeout=300)
    assert done.returncode == 2 and "agent.mae_online) reads the front camera only" in done.stderr, done.stderr
    assert not (tmp_path / "o" / "supervisord.conf").exists()       # refused before any node was started


@pytest.fixture(scope="module")
def demo_store(tmp_path_factory):
    from robohorizon_nodes.train import demos as demo_io

    out = tmp_path_factory.mktemp("demos") / "store"
    demo_io.generate_demos(TASK, 3, out, 64, printer=lambda s: None)
    return out


@pytest.mark.slow
def test_a_run_on_front_and_wrist_trains_caches_both_and_reevaluates_as_the_trainer_evaluated(demo_store, tmp_path):
    from robohorizon_nodes.results.run_eval import evaluate_run

    out = tmp_path / "run"
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(REPO))
    done = subprocess.run([sys.executable, "-m", "robohorizon_nodes.cli.main", "train", "--in-process", "--task", TASK,
                           "--preset", "tiny", "--mae", "random:0", "--demos", str(demo_store), "--out", str(out),
                           "--set", "policy_views=[front, wrist]"], capture_output=True, text=True, env=env,
                          cwd=REPO, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    n, d = FrontEncoder.from_spec("random:0").feat_shape
    assert "features (%d, %d)" % (2 * n, d) in done.stdout + done.stderr
    manifest = json.loads((out / "replay" / "manifest.json").read_text())
    assert manifest["feat_shape"] == [2 * n, d]
    result = evaluate_run(out, episodes=2, seed_base=10_000)
    own = json.loads((out / "eval.json").read_text())
    assert result["eval"]["per_episode"] == own["per_episode"]     # eval rebuilt the two-camera encoder
