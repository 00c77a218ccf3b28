"""``train.policy_views``: a policy that reads more cameras than the front one. Each camera is encoded alone by the
frozen KMV-MAE and the token rows are stacked in the configured order, in the encoder, in the replay's cached
features (augmented copies included), in each control step, and in a re-evaluated run; what cannot carry it (the
graph, an encoder trained online, a front-only representation) refuses it by name.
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


def test_the_train_config_and_the_trainer_refuse_what_cannot_carry_other_cameras(tmp_path):
    assert load_section("train", preset="cpu").policy_views == ("front",)      # the paper's front camera
    assert load_section("train", overrides={"policy_views": ["front", "wrist"]}).policy_views == ("front", "wrist")
    with pytest.raises((ConfigError, ValueError), match="policy_views"):
        load_section("train", overrides={"policy_views": ["front", "gripper_cam"]})
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(REPO))
    graph = subprocess.run([sys.executable, "-m", "robohorizon_nodes.cli.main", "train", "--task", TASK, "--preset",
                            "tiny", "--mae", "random:0", "--out", str(tmp_path / "g"),
                            "--set", "policy_views=[front, wrist]"], capture_output=True, text=True, env=env,
                           cwd=REPO, timeout=300)
    assert graph.returncode == 2 and "encode the front camera only; add --in-process" in graph.stderr, graph.stderr


def test_an_encoder_trained_online_refuses_other_cameras(demo_store, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(REPO))
    done = subprocess.run([sys.executable, "-m", "robohorizon_nodes.cli.main", "train", "--in-process", "--task", TASK,
                           "--preset", "tiny", "--mae", "random:0", "--demos", str(demo_store), "--out",
                           str(tmp_path / "o"), "--set", "policy_views=[front, wrist]",
                           "--agent-set", "agent.mae_online=true", "--agent-set", "replay.stored_views=[front, "
                           "left_shoulder, right_shoulder, wrist]"], capture_output=True, text=True, env=env,
                          cwd=REPO, timeout=300)
    assert done.returncode == 2 and "agent.mae_online) reads the front camera only" in done.stderr, done.stderr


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
