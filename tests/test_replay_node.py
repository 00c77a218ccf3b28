"""replay_node: in-process service tests on a real simulator episode and a random KMV-MAE (mae_run:=random:0), and
a kill -9 test of the real process during an insert and during its manifest update."""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest
import torch
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from robohorizon_msgs.srv import InsertChunk, SampleBatch
from robohorizon_nodes import graph_names
from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.action_space import to_policy
from robohorizon_nodes.data.replay_chunks import episode_key
from robohorizon_nodes.nodes.replay_node import ReplayNode
from robohorizon_nodes.ros.convert import episode_to_chunk
from robohorizon_nodes.sense.front_encoder import FrontEncoder
from tests.ros_harness import RosHarness
from tests.test_data_replay_chunks import piece
from tests.waiting import wait_until

torch.set_num_threads(1)
INSERT, SAMPLE, STATS = ("/robohorizon/replay_node/insert", "/robohorizon/replay_node/sample",
                         "/robohorizon/replay_node/stats")
MAX_DELTA_M = 0.02
BOUNDS = (0, 4, 8, 12)  # three chunks of four steps
NODE_PARAMS = {"mae_run": "random:0", "stored_views": ["front"], "augmented_copies": 1, "batch_size": 4,
               "seq_len": 6, "min_size_to_sample": 1, "samples_per_insert": 1.0, "error_buffer": 1000.0,
               "max_message_bytes": 300_000, "stats_period_s": 0.0,
               "rate_limit_inserts": False, "insert_error_buffer": 0.0}  # (the cpu preset's are on; tests opt in)


@pytest.fixture(scope="module")
def episode():
    """12 steps of the phone_on_base expert at 64 px (the cpu presets' resolution)."""
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.scene import Scene

    with Scene(load_section("sim", preset="cpu", overrides={"max_steps": 11})) as scene:
        ep = rollout_expert(scene, "phone_on_base", seed=0)
    assert len(ep) == 12 and ep.resolution == 64
    return ep


def chunk_msg(ep, index, actor="pair0", episode_id=3, **changes):
    a, b = BOUNDS[index], BOUNDS[index + 1]
    return episode_to_chunk(piece(ep, a, b, **changes), actor_id=actor, episode_id=episode_id, chunk_index=index,
                            last_chunk=index == len(BOUNDS) - 2)


def make_node(ros, root, **overrides):
    params = {**NODE_PARAMS, "root": str(root), **overrides}
    node = ros.add(ReplayNode(context=ros.context,
                              parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
    peer = ros.add(Node("replay_test_peer", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
    return node, peer.create_client(InsertChunk, INSERT), peer.create_client(SampleBatch, SAMPLE), \
        peer.create_client(Trigger, STATS)


def call_insert(ros, client, msg):
    return ros.call(client, InsertChunk.Request(chunk=msg), timeout_s=30.0)


def decode_batch(res):
    b, t = res.batch_size, res.sequence_length
    return {"feat": np.frombuffer(res.features, "<f2").reshape(b, t, res.num_tokens, res.feature_dim),
            "action": np.asarray(res.actions, np.float32).reshape(b, t, res.action_dim),
            "reward": np.asarray(res.rewards, np.float32).reshape(b, t),
            "is_first": np.asarray(res.is_first, bool).reshape(b, t),
            "is_demo": np.asarray(res.is_demo, bool).reshape(b, t),
            "horizon_id": np.asarray(res.horizon_id).reshape(b, t),
            "steps_to_horizon_end": np.asarray(res.steps_to_horizon_end).reshape(b, t)}


def test_chunks_of_a_real_episode_are_sampled_as_the_encoder_and_the_episode_say(ros, tmp_path, episode):
    node, insert, sample, _ = make_node(ros, tmp_path)
    replies = [call_insert(ros, insert, chunk_msg(episode, i)) for i in (0, 2, 1)]
    assert all(r.ok and not r.duplicate for r in replies), [r.message for r in replies]
    assert [r.episodes for r in replies] == [0, 0, 1] and replies[-1].steps == 12
    res = ros.call(sample, SampleBatch.Request(batch_size=4, sequence_length=6, seed=5, clean=True))
    assert res.ok, res.message
    assert (res.feature_dtype, res.num_tokens, res.feature_dim, res.replay_steps) == ("float16", 16, 128, 12)
    batch = decode_batch(res)
    feat_all = FrontEncoder.from_spec("random:0")(episode.images[:, 0]).astype(np.float16)  # (12, 16, 128)
    action_in = np.zeros((12, 4), np.float32)
    action_in[1:] = to_policy(episode.action[:-1], MAX_DELTA_M)  # CONTRACT.md: action[t] led to obs t
    entry = node.replay.storage.find(episode_key("pair0", 3))
    for row in range(4):
        # sequences run through consecutive steps, wrapping to step 0 where is_first marks a new episode
        start = next(s for s in range(12) if np.allclose(batch["feat"][row, 0], feat_all[s], atol=2e-2))
        steps, s = [], start
        for t in range(6):
            s = 0 if (t > 0 and batch["is_first"][row, t]) else (start if t == 0 else s + 1)
            steps.append(s)
        np.testing.assert_allclose(batch["feat"][row].astype(np.float32), feat_all[steps].astype(np.float32),
                                   atol=2e-2, rtol=2e-3)
        np.testing.assert_allclose(batch["action"][row], action_in[steps], atol=1e-6)
        np.testing.assert_array_equal(batch["reward"][row], episode.reward[steps])
        np.testing.assert_array_equal(batch["is_first"][row], np.asarray(steps) == 0)
        assert batch["horizon_id"][row].tolist() == [sum(k <= s for k in entry["keyframes"]) for s in steps]
    assert not batch["is_demo"].any() and (batch["steps_to_horizon_end"] >= 1).all()


def test_a_sample_is_served_while_a_chunk_is_being_encoded(tmp_path, episode):
    """The learner once waited for data 58-65% of its time while replay_node, on one thread, encoded actors'
    chunks. On run_node's two-thread executor a sample must come back while a slow insert is still encoding."""
    from tests.ros_harness import RosHarness

    harness = RosHarness(threads=2)
    try:
        node, insert, sample, _ = make_node(harness, tmp_path)
        for i in range(3):
            assert call_insert(harness, insert, chunk_msg(episode, i)).ok
        fast, encoding = node.replay.encoder, {"started": 0.0}

        def slow_encoder(images):
            encoding["started"] = time.monotonic()
            time.sleep(3.0)
            return fast(images)

        node.replay.encoder = slow_encoder
        harness.spin_until(lambda: insert.service_is_ready(), 5.0, "insert service")
        pending = insert.call_async(InsertChunk.Request(chunk=chunk_msg(episode, 0, episode_id=4)))
        harness.spin_until(lambda: encoding["started"] > 0, 10.0, "the slow insert to start encoding")
        res = harness.call(sample, SampleBatch.Request(batch_size=4, sequence_length=6, seed=1), timeout_s=10.0)
        served_after_s = time.monotonic() - encoding["started"]
        assert res.ok, res.message
        assert not pending.done() and served_after_s < 2.0, \
            f"the sample waited {served_after_s:.1f} s behind an encoding insert"
        harness.spin_until(pending.done, 20.0, "the slow insert")
        assert pending.result().ok, pending.result().message
    finally:
        harness.close()


def test_duplicates_are_acknowledged_and_store_nothing_twice(ros, tmp_path, episode):
    node, insert, _, stats = make_node(ros, tmp_path)
    first = call_insert(ros, insert, chunk_msg(episode, 0))
    again = call_insert(ros, insert, chunk_msg(episode, 0))
    assert first.ok and not first.duplicate and again.ok and again.duplicate, again.message
    for i in (1, 2):
        call_insert(ros, insert, chunk_msg(episode, i))
    for i in (0, 1, 2):
        res = call_insert(ros, insert, chunk_msg(episode, i))
        assert res.ok and res.duplicate and (res.episodes, res.steps) == (1, 12), res.message
    counters = json.loads(ros.call(stats, Trigger.Request()).message)
    assert (counters["episodes"], counters["steps"], counters["inserts"], counters["duplicates"]) == (1, 12, 3, 4)
    changed = call_insert(ros, insert, chunk_msg(episode, 1, seed=5))
    assert not changed.ok and "differs from the stored one" in changed.message


def _truncate_images(m):
    m.images = bytes(m.images)[:-3]


def _nan_reward(m):
    m.rewards[2] = float("nan")


def _three_action_columns(m):
    m.action_dim, m.actions = 3, m.actions[:3 * m.num_steps]


def _rename_front(m):
    m.view_names = ["frontal"] + list(m.view_names[1:])


def _unknown_task(m):
    m.task = "juggle_chainsaws"


# max_message_bytes caps the whole request, strings included (counting only the arrays let a 70 MB description
# or meta_json in); tests/test_replay_hostile_requests.py holds the other harsh requests.
def _long_description(m):
    m.description = "d" * 300_001


def _long_meta(m):
    m.meta_json = json.dumps({"note": "m" * 300_001})


def _many_state_names(m):
    m.state_names = list(m.state_names) + [f"s{i}" for i in range(60_000)]


def _long_actor_id(m):
    m.actor_id = "a" * 257


REFUSED_CHUNKS = {
    "wrong array size": (_truncate_images, "images: "),
    "nan reward": (_nan_reward, "Episode.reward: holds NaN"),
    "action width": (_three_action_columns, "expected 4 columns"),
    "view names": (_rename_front, "lacks ['front']"),
    "unknown task": (_unknown_task, "unknown task 'juggle_chainsaws'"),
    "long description": (_long_description, "more than max_message_bytes 300000"),
    "long meta_json": (_long_meta, "more than max_message_bytes 300000"),
    "many state names": (_many_state_names, "more than max_message_bytes 300000"),
    "long actor_id": (_long_actor_id, "actor_id: a name of 257 characters"),
}


@pytest.mark.parametrize("case", sorted(REFUSED_CHUNKS))
def test_a_malformed_or_oversize_chunk_is_refused_naming_why_and_the_node_keeps_serving(ros, tmp_path, episode, case):
    _, insert, _, stats = make_node(ros, tmp_path)
    corrupt, reason = REFUSED_CHUNKS[case]
    msg = chunk_msg(episode, 0)
    corrupt(msg)
    res = call_insert(ros, insert, msg)
    assert not res.ok and reason in res.message, res.message
    assert (res.episodes, res.steps) == (0, 0) and not list((tmp_path / "staging").iterdir())
    assert call_insert(ros, insert, chunk_msg(episode, 0)).ok  # still serving, and the good chunk goes in
    assert json.loads(ros.call(stats, Trigger.Request()).message)["refusals"] == 1


def test_wrong_resolution_and_oversize_chunks_are_refused(ros, tmp_path, episode):
    _, insert, _, _ = make_node(ros, tmp_path)
    small = episode_to_chunk(piece(episode, 0, 4, images=episode.images[:4, :, ::2, ::2].copy()), actor_id="p",
                             episode_id=0, chunk_index=0, last_chunk=False)
    res = call_insert(ros, insert, small)
    assert not res.ok and "resolution (32, 32), replay stores 64 x 64" in res.message, res.message
    big = episode_to_chunk(episode, actor_id="p", episode_id=1, chunk_index=0, last_chunk=True)  # ~590 kB
    res = call_insert(ros, insert, big)
    assert not res.ok and "more than max_message_bytes 300000" in res.message, res.message
    assert call_insert(ros, insert, chunk_msg(episode, 0)).ok


def test_the_rate_limiter_refuses_samples_with_a_reason_without_blocking(ros, tmp_path, episode):
    _, insert, sample, _ = make_node(ros, tmp_path, min_size_to_sample=12, samples_per_insert=1.0, error_buffer=4.0)
    call_insert(ros, insert, chunk_msg(episode, 0))
    early = ros.call(sample, SampleBatch.Request(batch_size=2, sequence_length=4))
    assert not early.ok and "min_size_to_sample 12" in early.message  # nothing complete yet
    for i in (1, 2):
        call_insert(ros, insert, chunk_msg(episode, i))
    ok = [ros.call(sample, SampleBatch.Request(batch_size=2, sequence_length=4)) for _ in range(3)]
    assert [r.ok for r in ok] == [True, True, False], [r.message for r in ok]  # 4 sequences of error buffer
    assert "rate limited" in ok[-1].message


# ---- kill -9 of the real process -------------------------------------------------------------------------------
def _wait_for(pred, timeout_s, what, proc):
    wait_until(pred, timeout_s, what, interval_s=0.1, details=proc.log_text,
               died=lambda: None if proc.alive() else "replay_node died")


@pytest.mark.e2e
def test_kill_9_during_an_insert_and_during_the_manifest_update_loses_no_acked_chunk(node_processes, tmp_path,
                                                                                    episode):
    root = tmp_path / "replay"
    args = ["--ros-args", "-p", f"root:={root}"] + [
        a for k, v in NODE_PARAMS.items()
        for a in ("-p", f"{k}:={json.dumps(v) if isinstance(v, list) else v}")]
    harness = RosHarness(domain_id=node_processes.domain_id)
    try:
        peer = harness.add(Node("kill_test_peer", namespace=graph_names.DEFAULT_NAMESPACE, context=harness.context))
        acked = {}

        def start(pause: str | None):
            proc = node_processes("replay_node.sh", *args, env={"ROBOHORIZON_TEST_PAUSE_AT": pause or ""})
            _wait_for(lambda: "replay_node ready" in proc.log_text(), 120.0, "replay_node ready", proc)
            client = peer.create_client(InsertChunk, INSERT)
            harness.spin_until(client.service_is_ready, 60.0, "replay_node's ~/insert")
            return proc, client

        def call(proc, client, msg):
            """As an actor does: a deadline per call and a retry (the killed server's endpoints may still be in the
            graph for a moment, so a first request can go nowhere); inserts are idempotent, so retrying is safe."""
            for _ in range(6):
                future = client.call_async(InsertChunk.Request(chunk=msg))
                try:
                    harness.spin_until(future.done, 10.0, "an insert reply")
                    return future.result()
                except TimeoutError:
                    client.remove_pending_request(future)
                    if not proc.alive():
                        break
            pytest.fail(f"no reply to an insert (node alive: {proc.alive()}); log:\n{proc.log_text()}")

        def kill_when_paused(proc, client, msg, point):
            future = client.call_async(InsertChunk.Request(chunk=msg))
            _wait_for(lambda: f"paused at {point}" in proc.log_text(), 60.0, f"the pause at {point}", proc)
            os.killpg(proc.pid, signal.SIGKILL)
            proc.proc.wait(timeout=10)
            harness.spin_for(0.2)
            assert not future.done()  # never acknowledged
            peer.destroy_client(client)

        proc, client = start("stage:1")  # the second chunk's staging pauses with its temp file fsynced
        res = call(proc, client, chunk_msg(episode, 0))
        assert res.ok and not res.duplicate
        acked[0] = res
        kill_when_paused(proc, client, chunk_msg(episode, 1), "stage")

        proc, client = start("manifest")  # the episode's commit pauses before the manifest's rename
        for i in (0, 1):  # the actor's retries: chunk 0 was acked (duplicate), chunk 1 was not
            res = call(proc, client, chunk_msg(episode, i))
            assert res.ok and res.duplicate == (i == 0), res.message
            acked[i] = res
        kill_when_paused(proc, client, chunk_msg(episode, 2), "manifest")

        proc, client = start(None)  # the complete staged episode is committed on open
        res = call(proc, client, chunk_msg(episode, 2))
        assert res.ok and res.duplicate and (res.episodes, res.steps) == (1, 12), res.message
        for i in (0, 1):
            again = call(proc, client, chunk_msg(episode, i))
            assert again.ok and again.duplicate and (again.episodes, again.steps) == (1, 12)
        assert proc.stop() == 0
    finally:
        harness.close()
    from robohorizon_nodes.data.replay_storage import ReplayStorage

    storage = ReplayStorage(root, json.loads((root / "manifest.json").read_text())["layout"])  # verifies sha256s
    assert len(storage.entries) == 1 and storage.entries[0]["length"] == 12
    np.testing.assert_array_equal(storage.load_frames(storage.entries[0])[:, 0], episode.images[:, 0])
    np.testing.assert_array_equal(storage.load_steps(storage.entries[0])["action"], episode.action)
    assert not list((root / "staging").iterdir()) and not list(root.glob(".*.tmp*"))  # torn temp files removed


def test_with_rate_limit_inserts_an_actor_ahead_of_the_learner_is_refused_until_it_samples(ros, tmp_path, episode):
    _, insert, sample, _ = make_node(ros, tmp_path, rate_limit_inserts=True, min_size_to_sample=4,
                                     samples_per_insert=1.0, error_buffer=4.0)
    assert all(call_insert(ros, insert, chunk_msg(episode, i)).ok for i in (0, 1, 2))  # 12 steps committed
    ahead = call_insert(ros, insert, chunk_msg(episode, 0, episode_id=4))
    assert not ahead.ok and "wait for the learner to sample" in ahead.message, ahead.message
    assert all(ros.call(sample, SampleBatch.Request(batch_size=2, sequence_length=4)).ok for _ in range(4))
    assert call_insert(ros, insert, chunk_msg(episode, 0, episode_id=4)).ok  # 8 sequences drawn: within the buffer


def test_demo_only_batches_neither_need_nor_move_the_rate_limiter(ros, tmp_path, episode):
    """200 demo-only pretraining updates counted as samples would let actors lead the ratio by thousands of steps."""
    store = demo_store(tmp_path / "demos", episode, labelled=True)
    node, insert, sample, stats = make_node(ros, tmp_path / "replay", demo_store=str(store), task="phone_on_base",
                                            rate_limit_inserts=True, min_size_to_sample=4, samples_per_insert=1.0,
                                            error_buffer=1000.0, insert_error_buffer=4.0)
    before = json.loads(ros.call(stats, Trigger.Request()).message)["limiter_diff"]
    for _ in range(5):
        assert ros.call(sample, SampleBatch.Request(batch_size=4, sequence_length=6, demo_only=True)).ok
    assert json.loads(ros.call(stats, Trigger.Request()).message)["limiter_diff"] == before
    assert ros.call(sample, SampleBatch.Request(batch_size=4, sequence_length=6)).ok
    assert json.loads(ros.call(stats, Trigger.Request()).message)["limiter_diff"] == before - 4


def test_bad_parameters_fail_start_up_with_the_field_named(ros, tmp_path):
    from robohorizon_nodes.config import ConfigError

    with pytest.raises(ConfigError, match="parameter root"):
        ReplayNode(context=ros.context, parameter_overrides=[Parameter("mae_run", value="random:0")])
    with pytest.raises(ValueError, match="mae_run: expected random:<integer seed>"):
        ReplayNode(context=ros.context, parameter_overrides=[Parameter("root", value=str(tmp_path)),
                                                             Parameter("mae_run", value="random:x")])
    with pytest.raises(ConfigError, match="encodes 64 px, replay resolution is 96"):
        ReplayNode(context=ros.context, parameter_overrides=[Parameter("root", value=str(tmp_path)),
                                                             Parameter("mae_run", value="random:0"),
                                                             Parameter("resolution", value=96)])


def demo_store(root, episode, labelled: bool):
    """An episode store of two copies of ``episode`` (seeds 5, 6); labelled: reward[t] = 100 * seed + t."""
    import dataclasses

    from robohorizon_nodes.data.episode_store import EpisodeStore

    store = EpisodeStore(root)
    for seed in (5, 6):
        i = store.append(dataclasses.replace(episode, seed=seed))
        if labelled:
            store.write_reward_labels(i, 100.0 * seed + np.arange(len(episode)), episode.stage,
                                      {"program_sha256": "test", "backend": "test"})
    return root


def test_demo_store_fills_the_demo_pool_once_with_the_stores_labels(ros, tmp_path, episode):
    from robohorizon_nodes.config import ConfigError

    with pytest.raises(ConfigError, match="no reward labels.*robohorizon reward"):
        make_node(ros, tmp_path / "r0", demo_store=str(demo_store(tmp_path / "raw", episode, False)),
                  task="phone_on_base")
    store = str(demo_store(tmp_path / "labelled", episode, True))
    node, insert, sample, stats = make_node(ros, tmp_path / "r1", demo_store=store, task="phone_on_base")
    assert sorted(e["key"] for e in node.replay.episodes) == ["demo-5", "demo-6"]
    assert all(e["pool"] == "demo" for e in node.replay.episodes)
    res = ros.call(sample, SampleBatch.Request(batch_size=4, sequence_length=6, seed=1, demo_only=True))
    assert res.ok, res.message
    rewards = set(np.asarray(res.rewards).astype(int).tolist())      # the store's labels, not the sim's rewards
    assert rewards <= {100 * s + t for s in (5, 6) for t in range(len(episode))} and len(rewards) > 1
    before = node.replay.checksums()
    again = make_node(ros, tmp_path / "r1", demo_store=store, task="phone_on_base")[0]   # a restart: no-op
    assert again.replay.checksums() == before and again.replay.online_steps_inserted == 0


def test_sample_replies_carry_the_monotonic_online_step_count(ros, tmp_path, episode):
    node, insert, sample, _ = make_node(ros, tmp_path, demo_store=str(demo_store(tmp_path / "d", episode, True)),
                                        task="phone_on_base")
    assert all(call_insert(ros, insert, chunk_msg(episode, i)).ok for i in (0, 1, 2))
    res = ros.call(sample, SampleBatch.Request(batch_size=2, sequence_length=4))
    assert res.ok, res.message
    assert (res.replay_steps, res.online_steps_inserted) == (36, 12)     # 2 demos of 12 + one online episode
