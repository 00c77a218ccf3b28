"""The replay's serving options: uint8 frames for an online encoder (agent.mae_online) and proprioception
(agent.proprio), both off by default and recorded so a replay is not reopened in the other frame mode."""

import numpy as np
import pytest
import torch

from robohorizon_nodes.data.episode import EpisodeBuilder, proprio_vector
from robohorizon_nodes.data.replay import Replay
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter
from tests.test_data_replay import MAX_DELTA_M, RES, CountingEncoder, cfg

torch.set_num_threads(1)


def episode_with_views(length: int, tag: int, seed: int = 0):
    """View v of step t = the constant tag * 12 + t + 50 * v; joint_pos[t] = t / 10 + column / 100; finger gap
    = t / 1000 m."""
    b = EpisodeBuilder("phone_on_base", seed, ("x",))
    for t in range(length):
        images = np.stack([np.full((RES, RES, 3), tag * 12 + t + 50 * v, np.uint8) for v in range(4)])
        b.add(images=images, joint_pos=t / 10 + np.arange(9) / 100, joint_vel=np.ones(9), gripper_open=1.0,
              gripper_opening_m=t / 1000, state=[0.0], action=[0.001 * t, 0.0, 0.0, 1.0], reward=float(t))
    return b.build()


def open_views_replay(root, encoder=None, **kw):
    views = ["front", "left_shoulder", "right_shoulder", "wrist"]
    return Replay(root, cfg(stored_views=views, seq_len=10, batch_size=6), encoder or CountingEncoder(),
                  KeyHorizonSegmenter(), MAX_DELTA_M, seed=1, **kw)


def test_serve_frames_gives_uint8_front_and_views_instead_of_features_and_caches_one_copy(tmp_path):
    encoder = CountingEncoder()
    replay = open_views_replay(tmp_path, encoder, serve_frames=True)
    for tag in range(3):
        replay.insert(episode_with_views(8, tag, seed=tag), demo=tag == 0)
    assert encoder.images_seen == 3 * 8            # the clean copy only (augmented copies would be stale at once)
    batch = replay.sample(clean=True)
    assert "feat" not in batch and batch["front"].dtype == np.uint8 and batch["frames"].dtype == np.uint8
    assert batch["frames"].shape == (6, 10, 4, RES, RES, 3) and batch["front"].shape == (6, 10, RES, RES, 3)
    step = batch["frames"][:, :, 0, 0, 0, 0].astype(int) % 12      # the front view's value names its step
    np.testing.assert_array_equal(batch["is_first"], step == 0)
    np.testing.assert_array_equal(batch["reward"], step)
    for v in range(4):                                               # every view, aligned with the step
        np.testing.assert_array_equal(batch["frames"][:, :, v, 0, 0, 0].astype(int) - 50 * v,
                                      batch["frames"][:, :, 0, 0, 0, 0])
    np.testing.assert_array_equal(batch["front"], batch["frames"][:, :, 0])
    augmented = replay.sample(batch_size=40)                         # 2 of 3 rows augmented afresh (cpu: 4 of 5)
    changed = (augmented["front"] != augmented["frames"][:, :, 0]).any((1, 2, 3, 4))
    assert 0.3 < changed.mean() < 0.95, changed.mean()


def test_a_replay_is_reopened_only_in_the_frame_mode_it_was_made_in(tmp_path):
    open_views_replay(tmp_path / "a", serve_frames=True).insert(episode_with_views(5, 0), demo=True)
    assert len(open_views_replay(tmp_path / "a", serve_frames=True)) == 1
    with pytest.raises(ValueError, match="cached_features"):
        open_views_replay(tmp_path / "a")
    open_views_replay(tmp_path / "b").insert(episode_with_views(5, 0), demo=True)
    with pytest.raises(ValueError, match="cached_features"):
        open_views_replay(tmp_path / "b", serve_frames=True)


def test_serve_proprio_gives_each_steps_joint_positions_and_finger_gap(tmp_path):
    replay = open_views_replay(tmp_path, serve_proprio=True)
    replay.insert(episode_with_views(8, 0), demo=True)
    batch = replay.sample(clean=True)
    step = np.rint(batch["reward"]).astype(int)
    assert batch["proprio"].shape == (6, 10, 10) and batch["proprio"].dtype == np.float32
    np.testing.assert_allclose(batch["proprio"], proprio_vector(step[..., None] / 10 + np.arange(9) / 100,
                                                                step / 1000), atol=1e-6)
    assert "proprio" not in open_views_replay(tmp_path).sample(clean=True)     # off: the batch is as before


def test_proprio_vector_refuses_another_joint_count():
    with pytest.raises(ValueError, match="joint_pos"):
        proprio_vector(np.zeros((3, 7)), np.zeros(3))


def test_a_frames_batch_is_sized_by_its_frames_so_an_oversized_one_is_refused_up_front(tmp_path):
    """replay_node refuses a batch it could never send before sampling it; with frames that is every stored view
    and the front view of every step (plus the proprioception), not the cached features' bytes."""
    from robohorizon_msgs.srv import SampleBatch
    from robohorizon_nodes.ros.sample_batch import batch_to_response

    replay = open_views_replay(tmp_path, serve_frames=True, serve_proprio=True)
    for tag in range(2):
        replay.insert(episode_with_views(8, tag, seed=tag), demo=tag == 0)
    batch = replay.sample(batch_size=3, seq_len=5)
    response = batch_to_response(batch, SampleBatch.Response(), replay_steps=0)
    sent = sum(len(bytes(getattr(response, f))) for f in ("frames", "front", "features"))
    sent += 4 * (len(response.proprio) + len(response.actions) + len(response.rewards)) \
        + 3 * 15 + 4 * (len(response.horizon_id) + len(response.steps_to_horizon_end))
    assert replay.batch_bytes(3, 5) == sent
    frame_bytes = 5 * RES * RES * 3          # four stored views and the front view of one step
    replay.cfg.max_message_bytes = 10 * frame_bytes
    assert "exceeds max_message_bytes" in replay.sample_size_refusal(2, 5)
    assert replay.sample_size_refusal(1, 5) is None
