"""ROS-free pieces of the actor/learner graph: the actor's chunk spool (bounded, survives a restart, torn files
dropped), retry backoff, policy-weight checks, the learner's update schedule, episode recording by step id,
durable counters and the SampleBatch codec."""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest

from robohorizon_nodes.graph.backoff import Backoff
from robohorizon_nodes.graph.chunk_spool import ChunkSpool
from robohorizon_nodes.graph.durable_counter import DurableCounter
from robohorizon_nodes.data.episode_recorder import EpisodeRecorder, chunk_slices
from robohorizon_nodes.graph.policy_bundle import WeightsCheck, agent_config_yaml, bundle_fields
from robohorizon_nodes.train.update_schedule import UpdateSchedule


# ---- spool ------------------------------------------------------------------------------------------------------
def test_spool_keeps_chunks_in_order_across_a_restart(tmp_path):
    spool = ChunkSpool(tmp_path, max_bytes=10_000, max_chunks=10)
    for i in range(4):
        assert spool.put(f"a/1/{i}", bytes([i]) * 100) == []
    spool.ack("a/1/1")
    reopened = ChunkSpool(tmp_path, max_bytes=10_000, max_chunks=10)
    assert reopened.pending() == ["a/1/0", "a/1/2", "a/1/3"]
    assert reopened.read("a/1/2") == bytes([2]) * 100 and reopened.bytes_used == 300
    reopened.put("a/2/0", b"x")                      # new chunks go after the old ones
    assert ChunkSpool(tmp_path, 10_000, 10).pending()[-1] == "a/2/0"


def test_spool_drops_the_oldest_when_full_by_count_or_bytes(tmp_path):
    spool = ChunkSpool(tmp_path, max_bytes=1_000, max_chunks=3)
    for i in range(3):
        spool.put(f"k{i}", b"." * 100)
    assert spool.put("k3", b"." * 100) == ["k0"]                 # count bound
    assert spool.put("k4", b"." * 800) == ["k1"]                # byte bound: 200 + 800 <= 1000
    assert spool.put("k5", b"." * 50) == ["k2"]                 # count bound again (1000 bytes in 3 files)
    assert spool.pending() == ["k3", "k4", "k5"] and spool.bytes_used == 950 and spool.dropped_total == 3
    assert spool.put("huge", b"." * 1_001) == ["huge"] and "huge" not in spool   # alone too large: refused
    assert len(list(tmp_path.glob("*.chunk"))) == 3              # the disk holds what the index says


def test_spool_put_is_idempotent_and_ack_of_unknown_is_harmless(tmp_path):
    spool = ChunkSpool(tmp_path, 1_000, 10)
    spool.put("k", b"first")
    spool.put("k", b"second")
    spool.ack("nope")
    assert spool.pending() == ["k"] and spool.read("k") == b"first"


def test_a_torn_spool_file_is_dropped_with_a_reason(tmp_path):
    spool = ChunkSpool(tmp_path, 1_000, 10)
    spool.put("good", b"g" * 50)
    spool.put("bad", b"b" * 50)
    bad = sorted(tmp_path.glob("*.chunk"))[1]
    bad.write_bytes(bad.read_bytes()[:-10])                      # a torn write
    reopened = ChunkSpool(tmp_path, 1_000, 10)
    assert reopened.pending() == ["good"] and "does not match" in reopened.problems[0]


# ---- backoff ----------------------------------------------------------------------------------------------------
def test_backoff_grows_to_its_cap_and_logs_an_outage_once():
    backoff = Backoff(initial_s=0.1, max_s=1.0, factor=2.0, jitter=0.0)
    assert backoff.ready(0.0)
    starts = [backoff.failure(0.0) for _ in range(6)]
    assert starts == [True] + [False] * 5                        # log once per outage
    assert backoff.delay_s() == 1.0 and not backoff.ready(0.99) and backoff.ready(1.0)
    assert backoff.success() and not backoff.success()           # "back" logged once
    backoff.failure(5.0)
    assert backoff.delay_s() == pytest.approx(0.1) and backoff.ready(5.1) and not backoff.ready(5.05)


def test_backoff_jitter_stays_within_its_fraction():
    backoff = Backoff(initial_s=1.0, max_s=1.0, jitter=0.25, seed=1)
    backoff.failure(0.0)
    delays = [backoff.delay_s() for _ in range(200)]
    assert 0.75 <= min(delays) < max(delays) <= 1.0


@pytest.mark.parametrize("kwargs", [{"initial_s": 0}, {"initial_s": 2, "max_s": 1}, {"factor": 0.5},
                                    {"jitter": 1.0}])
def test_backoff_refuses_bad_settings(kwargs):
    with pytest.raises(ValueError):
        Backoff(**kwargs)


# ---- weights ----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_learner_bundle():
    import torch

    from robohorizon_nodes.act.learner import Learner
    from robohorizon_nodes.config import load_section

    torch.set_num_threads(1)
    cfg = load_section("agent", preset="tiny")
    return cfg, Learner(cfg, (4, 16), seed=0).export_policy()


def test_weights_with_a_corrupted_blob_or_another_config_are_ignored(tiny_learner_bundle):
    cfg, bundle = tiny_learner_bundle
    check = WeightsCheck(cfg)
    good = bundle_fields(bundle, version=5, cfg=cfg)
    corrupted = bytearray(good["blob"])
    corrupted[len(corrupted) // 2] ^= 0xFF
    reason = check.reason(5, bytes(corrupted), good["sha256"], good["config_yaml"])
    assert reason.startswith("sha256 mismatch")
    other = agent_config_yaml(dataclasses.replace(cfg, deter=cfg.deter * 2))
    assert check.reason(5, good["blob"], good["sha256"], other).startswith("config mismatch: fields ['deter']")
    assert check.reason(5, good["blob"], good["sha256"], "{not: [yaml").startswith("config mismatch")
    assert check.reason(5, good["blob"], good["sha256"], good["config_yaml"]) is None
    check.version = 5
    assert check.reason(5, good["blob"], good["sha256"], good["config_yaml"]).startswith("not newer")
    assert check.ignored == 3
    assert check.first_time(reason) and not check.first_time("sha256 mismatch: another one")


def test_accepted_weights_load_into_the_policy(tiny_learner_bundle):
    from robohorizon_nodes.act.policy import Policy
    from robohorizon_nodes.graph.policy_bundle import policy_bundle

    cfg, bundle = tiny_learner_bundle
    fields = bundle_fields(bundle, version=3, cfg=cfg)
    assert fields["sha256"] == hashlib.sha256(fields["blob"]).hexdigest()
    policy = Policy(cfg, (4, 16), max_delta_m=0.02)
    policy.load_weights(policy_bundle(3, fields["blob"], fields["sha256"]))
    assert policy.version == 3 and policy.act(np.zeros((4, 16), np.float32), explore=False).shape == (4,)


# ---- schedule, counters -----------------------------------------------------------------------------------------
def test_update_schedule_pretrains_then_follows_the_env_step_ratio():
    schedule = UpdateSchedule(pretrain_updates=2, train_ratio=16)
    assert schedule.demo_only(0) and schedule.demo_only(1) and not schedule.demo_only(2)
    assert schedule.may_update(1, env_steps=0) and not schedule.may_update(2, env_steps=15)
    assert schedule.may_update(2, env_steps=16) and not schedule.may_update(3, env_steps=31)
    assert schedule.may_update(3, env_steps=32)
    assert schedule.rl_update_due(0, env_steps=16) and not schedule.rl_update_due(1, env_steps=31)


def test_durable_counter_never_repeats_after_a_restart(tmp_path):
    counter = DurableCounter(tmp_path / "v.json")
    assert [counter.next(), counter.next()] == [1, 2]
    again = DurableCounter(tmp_path / "v.json")
    assert again.next() == 3
    again.advance_to(10)
    assert DurableCounter(tmp_path / "v.json").next() == 11


# ---- episode recording ------------------------------------------------------------------------------------------
def _obs(ep, t):
    return {"step_id": t, "task": ep.task, "images_array": ep.images[t], "joint_pos": ep.joint_pos[t],
            "joint_vel": ep.joint_vel[t], "gripper_open": bool(ep.gripper_open[t] > 0.5),
            "gripper_opening_m": float(ep.gripper_opening_m[t]), "state": ep.state_dict(t),
            "success": bool(ep.success[t]), "done": t == len(ep) - 1}


def test_recorder_rebuilds_the_episode_with_rewards_attached_by_step_id(demo):
    rec = EpisodeRecorder(7, demo.seed, demo.description, meta=dict(demo.meta))
    for t in range(len(demo)):
        rec.add_observation(_obs(demo, t))
        if t < len(demo) - 1:
            rec.set_action(t, demo.action[t])
    for t in reversed(range(len(demo))):                        # rewards in any order
        assert rec.missing_rewards() == list(range(t + 1))
        rec.add_reward(t, float(t), t % 3)
    episode = rec.build()
    assert rec.done and np.array_equal(episode.reward, np.arange(len(demo), dtype=np.float32))
    assert np.array_equal(episode.images, demo.images) and np.array_equal(episode.action, demo.action)
    assert np.array_equal(episode.stage, np.arange(len(demo)) % 3)
    parts = chunk_slices(episode, 8)
    assert [len(p) for p in parts][:-1] == [8] * (len(parts) - 1) and sum(map(len, parts)) == len(demo)
    assert np.array_equal(np.concatenate([p.state for p in parts]), episode.state)


def test_recorder_refuses_steps_out_of_order_and_a_missing_reward(demo):
    rec = EpisodeRecorder(1, 0)
    with pytest.raises(ValueError, match="expected 0"):
        rec.add_observation(_obs(demo, 1))
    rec.add_observation(_obs(demo, 0))
    small = dict(_obs(demo, 1), images_array=demo.images[1][:, :16, :16])
    with pytest.raises(ValueError, match="differ from step 0"):
        rec.add_observation(small)
    with pytest.raises(ValueError, match="no StepReward for steps \\[0\\]"):
        rec.build()


@pytest.fixture(scope="module")
def demo():
    from tests.graph_fixtures import expert_demo

    ep = expert_demo(0)
    return dataclasses.replace(ep, **{k: v[:30] for k, v in ep.arrays().items()})


# ---- SampleBatch codec ------------------------------------------------------------------------------------------
def test_sample_batch_response_round_trip_and_bad_sizes():
    from robohorizon_msgs.srv import SampleBatch
    from robohorizon_nodes.ros.sample_batch import batch_to_response, response_to_batch

    rng = np.random.default_rng(0)
    b, t = 3, 5
    batch = {"feat": rng.normal(size=(b, t, 4, 8)).astype(np.float16).astype(np.float32),
             "action": rng.uniform(-1, 1, (b, t, 4)).astype(np.float32), "reward": rng.normal(size=(b, t)).astype(
                 np.float32), "is_first": rng.random((b, t)) < 0.2, "is_demo": rng.random((b, t)) < 0.5,
             "success": rng.random((b, t)) < 0.1, "horizon_id": rng.integers(0, 4, (b, t)).astype(np.int32),
             "steps_to_horizon_end": rng.integers(1, 9, (b, t)).astype(np.int32)}
    response = batch_to_response(batch, SampleBatch.Response(), replay_steps=123, online_steps_inserted=456)
    back, steps = response_to_batch(response)
    assert steps == 456 and response.replay_steps == 123 and set(back) == set(batch)
    for key in batch:
        assert back[key].dtype == batch[key].dtype and np.array_equal(back[key], batch[key]), key
    response.rewards = response.rewards[:-1]
    with pytest.raises(ValueError, match="SampleBatch.rewards"):
        response_to_batch(response)


def test_a_frames_batch_with_proprioception_round_trips_without_features():
    """agent.mae_online / agent.proprio in the graph: the replay's uint8 frames, the learner's front view and the
    joint positions travel instead of cached features, byte for byte."""
    from robohorizon_msgs.srv import SampleBatch
    from robohorizon_nodes.ros.sample_batch import batch_to_response, response_to_batch

    rng = np.random.default_rng(1)
    b, t = 2, 3
    batch = {"frames": rng.integers(0, 256, (b, t, 4, 16, 16, 3), dtype=np.uint8),
             "front": rng.integers(0, 256, (b, t, 16, 16, 3), dtype=np.uint8),
             "proprio": rng.normal(size=(b, t, 9)).astype(np.float32),
             "action": rng.uniform(-1, 1, (b, t, 4)).astype(np.float32), "reward": rng.normal(size=(b, t)).astype(
                 np.float32), "is_first": rng.random((b, t)) < 0.2, "is_demo": rng.random((b, t)) < 0.5,
             "success": rng.random((b, t)) < 0.1, "horizon_id": rng.integers(0, 4, (b, t)).astype(np.int32),
             "steps_to_horizon_end": rng.integers(1, 9, (b, t)).astype(np.int32)}
    response = batch_to_response(batch, SampleBatch.Response(), replay_steps=7)
    assert len(response.features) == 0 and response.num_tokens == 0
    back, _ = response_to_batch(response)
    assert set(back) == set(batch)
    for key in batch:
        assert back[key].dtype == batch[key].dtype and np.array_equal(back[key], batch[key]), key
    response.front = bytes(response.front)[:-3]
    with pytest.raises(ValueError, match="SampleBatch.front"):
        response_to_batch(response)


# ---- demos of a graph run -----------------------------------------------------------------------------------------
def test_prepare_demo_store_labels_an_unlabelled_store_in_place_once(tmp_path):
    from robohorizon_nodes.data.episode_store import EpisodeStore
    from robohorizon_nodes.graph.demo_inputs import prepare_demo_store
    from tests.graph_fixtures import expert_demo

    store = EpisodeStore(tmp_path / "demos")
    for seed in (0, 1):
        store.append(expert_demo(seed))
    assert all(ep.reward_labels is None for ep in store.episodes_of("phone_on_base", with_images=False))
    lines = []
    out = prepare_demo_store("phone_on_base", tmp_path / "demos", tmp_path / "run", 64, 3, printer=lines.append)
    assert out == tmp_path / "demos" and (tmp_path / "run" / "reward_program.py").is_file()
    labelled = EpisodeStore(out, create=False).episodes_of("phone_on_base", with_images=False)
    assert all(ep.reward_labels and ep.reward_labels["program_sha256"] for ep in labelled)
    assert all(ep.reward.max() > 0 for ep in labelled)
    assert any("labelling" in line for line in lines)
    lines.clear()
    prepare_demo_store("phone_on_base", out, tmp_path / "run", 64, 3, printer=lines.append)
    assert not any("labelling" in line for line in lines)                # labelled already: left as it is
    with pytest.raises(ValueError, match="no episodes of lift_block"):
        prepare_demo_store("lift_block", out, tmp_path / "run", 64, 3, printer=lines.append)
