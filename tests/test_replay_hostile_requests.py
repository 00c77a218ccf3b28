"""replay_node against requests a harsh client sends: none may end the node, a refusal stores nothing and says why,
and a request that can never be served says so instead of "rate limited". In-process node tests (a
SingleThreadedExecutor spun from the test thread: an exception a callback lets out is raised in the test) on a real
simulator episode and a random KMV-MAE, as tests/test_replay_node.py."""

from __future__ import annotations

import json

import numpy as np
import pytest
from std_srvs.srv import Trigger

from robohorizon_msgs.srv import InsertChunk, SampleBatch
from robohorizon_nodes.data import codec
from robohorizon_nodes.data.replay_chunks import ChunkedInserts
from robohorizon_nodes.ros.convert import action_to_msg, episode_to_chunk, observation_to_msg
from tests.test_data_replay import make_episode, open_replay
from tests.test_data_replay_chunks import chunks_of, insert, piece
from tests.test_replay_node import MAX_DELTA_M, call_insert, chunk_msg, episode, make_node  # noqa: F401 (fixture)


def staged_files(root) -> list[str]:
    return sorted(p.name for p in (root / "staging").iterdir())


def counters(ros, stats) -> dict:
    return json.loads(ros.call(stats, Trigger.Request()).message)


def assert_refused_and_nothing_stored(ros, insert_client, stats, root, msg, reason: str):
    res = call_insert(ros, insert_client, msg)
    assert not res.ok and reason in res.message, res.message
    assert (res.episodes, res.steps) == (0, 0) and staged_files(root) == []
    assert counters(ros, stats)["refusals"] >= 1


def nested_meta(depth: int) -> str:
    return '{"a": ' + "[" * (depth - 1) + "]" * (depth - 1) + "}"


# ---- no request ends the node ------------------------------------------------------------------------------------
@pytest.mark.parametrize("depth", [100_000, 40])
def test_a_deeply_nested_meta_json_is_refused_naming_it_and_the_node_keeps_serving(ros, tmp_path, episode, depth):
    """100,000 levels raised RecursionError in json.loads, which the callback let out: the process ended. 40 levels
    decode but are more than META_MAX_DEPTH."""
    _, insert_client, _, stats = make_node(ros, tmp_path, max_message_bytes=1_000_000)   # 200 kB of brackets fit
    msg = chunk_msg(episode, 0)
    msg.meta_json = nested_meta(depth)
    assert_refused_and_nothing_stored(ros, insert_client, stats, tmp_path, msg, "meta_json: nested")
    assert call_insert(ros, insert_client, chunk_msg(episode, 0)).ok
    assert counters(ros, stats)["errors"] == 0   # a refusal with its reason, not an internal error


def test_an_unexpected_error_in_a_callback_is_answered_counted_and_the_node_keeps_serving(ros, tmp_path, episode):
    node, insert_client, sample_client, stats = make_node(ros, tmp_path)
    assert all(call_insert(ros, insert_client, chunk_msg(episode, i)).ok for i in (0, 1, 2))
    real_insert, real_sample = node.chunks.insert, node.replay.sample

    def broken(*_args, **_kwargs):
        raise KeyError("a bug the checks do not know")

    node.chunks.insert, node.replay.sample = broken, broken
    res = call_insert(ros, insert_client, chunk_msg(episode, 0, episode_id=4))
    assert not res.ok and res.message.startswith("internal error: KeyError"), res.message
    batch = ros.call(sample_client, SampleBatch.Request(batch_size=2, sequence_length=4))
    assert not batch.ok and batch.message.startswith("internal error: KeyError"), batch.message
    assert counters(ros, stats)["errors"] == 2
    node.chunks.insert, node.replay.sample = real_insert, real_sample
    assert call_insert(ros, insert_client, chunk_msg(episode, 0, episode_id=4)).ok
    assert ros.call(sample_client, SampleBatch.Request(batch_size=2, sequence_length=4)).ok


# ---- a refusal stores nothing ------------------------------------------------------------------------------------
def eight_joints(ep):
    return {"joint_pos": ep.joint_pos[:, :8].copy(), "joint_vel": ep.joint_vel[:, :8].copy()}


def test_a_chunk_with_the_wrong_joint_count_is_refused_before_anything_is_staged(ros, tmp_path, episode):
    """The 9-column check used to run at commit: the first chunk was staged (ok=true), the episode could never
    commit, its files stayed, and every start logged an ERROR for it."""
    _, insert_client, _, stats = make_node(ros, tmp_path)
    msg = chunk_msg(episode, 0, **eight_joints(piece(episode, 0, 4)))
    assert_refused_and_nothing_stored(ros, insert_client, stats, tmp_path, msg,
                                      "Episode.joint_pos: expected 9 columns")
    whole = episode_to_chunk(piece(episode, 0, 4, **eight_joints(piece(episode, 0, 4))), actor_id="pair0",
                             episode_id=9, chunk_index=0, last_chunk=True)
    assert_refused_and_nothing_stored(ros, insert_client, stats, tmp_path, whole, "expected 9 columns")
    reopened = make_node(ros, tmp_path)[0]
    assert reopened.chunks.commit_errors == {} and reopened.chunks.staged_chunks == 0


def test_a_malformed_chunk_is_refused_with_its_reason_while_the_limiter_holds_inserts_back(ros, tmp_path, episode):
    """Answered "rate limited", the actor would keep the chunk and retry it forever; refused, it drops it."""
    _, insert_client, _, stats = make_node(ros, tmp_path, rate_limit_inserts=True, min_size_to_sample=4,
                                           samples_per_insert=1.0, error_buffer=4.0)
    assert all(call_insert(ros, insert_client, chunk_msg(episode, i)).ok for i in (0, 1, 2))
    assert call_insert(ros, insert_client, chunk_msg(episode, 0, episode_id=4)).message.startswith("rate limited")
    bad = chunk_msg(episode, 0, episode_id=4, **eight_joints(piece(episode, 0, 4)))
    res = call_insert(ros, insert_client, bad)
    assert not res.ok and "expected 9 columns" in res.message, res.message
    assert counters(ros, stats)["refusals"] == 1


def test_a_commit_refused_after_the_checks_unstages_the_chunk_that_completed_it(tmp_path):
    inserts = ChunkedInserts(open_replay(tmp_path))
    (_, c0, _), (_, c1, _), (_, c2, _) = chunks_of(make_episode(12, tag=5))
    insert(inserts, c0, 0, False)
    insert(inserts, c1, 1, False)
    before = staged_files(tmp_path)

    def refuse(*_args, **_kwargs):
        raise ValueError("refused at commit")

    inserts.replay.insert = refuse
    with pytest.raises(ValueError, match="refused at commit"):
        insert(inserts, c2, 2, True)
    assert staged_files(tmp_path) == before and inserts.staged_chunks == 2   # the acknowledged chunks stay


def test_out_of_range_actions_are_refused_at_insert_and_the_limit_itself_is_accepted(ros, tmp_path, episode):
    """A gripper of 1e30 was stored and sampled back as 2e30, though the sample message says [-1, 1]."""
    _, insert_client, sample_client, stats = make_node(ros, tmp_path)
    cases = {(1, 3): (1e30, "gripper = 1e+30, outside [0, 1]"), (2, 3): (-0.5, "gripper = -0.5"),
             (0, 0): (0.5, "x = 0.5 m, beyond +-max_delta_m 0.02"), (3, 2): (-0.0201, "z = -0.0201 m")}
    for (step, col), (value, reason) in cases.items():
        action = episode.action[:4].copy()
        action[step, col] = value
        msg = chunk_msg(episode, 0, action=action)
        assert_refused_and_nothing_stored(ros, insert_client, stats, tmp_path, msg, f"step {step}: {reason}")
    at_limit = episode.action.copy()
    at_limit[:-1, :3] = np.float32(MAX_DELTA_M) * np.sign(at_limit[:-1, :3] + 1e-9)  # every axis at +-max_delta_m
    assert all(call_insert(ros, insert_client, chunk_msg(episode, i, action=at_limit[4 * i:4 * i + 4])).ok
               for i in (0, 1, 2))
    res = ros.call(sample_client, SampleBatch.Request(batch_size=4, sequence_length=6, seed=3))
    assert res.ok and np.abs(np.asarray(res.actions)).max() <= 1.0, res.message


# ---- size caps (strings included: tests/test_replay_node.py REFUSED_CHUNKS) ------------------------------------
def test_a_sample_that_can_never_be_served_says_so_before_the_rate_limiter(ros, tmp_path, episode):
    """Impossible sizes were answered "rate limited" (a client retries forever), and one huge legal request spent
    the limiter's whole budget."""
    _, insert_client, sample_client, stats = make_node(ros, tmp_path, max_sample_sequences=8, min_size_to_sample=100)
    for size, reason in (((9, 4), "more than max_sample_sequences 8"),
                         ((8, 100_000), "exceeds max_message_bytes 300000")):
        res = ros.call(sample_client, SampleBatch.Request(batch_size=size[0], sequence_length=size[1]))
        assert not res.ok and reason in res.message and "never" in res.message, res.message
        assert "rate limited" not in res.message
    early = ros.call(sample_client, SampleBatch.Request(batch_size=2, sequence_length=4))
    assert not early.ok and early.message.startswith("rate limited")    # a servable size waits, as before


def test_one_request_cannot_spend_the_limiters_budget(ros, tmp_path, episode):
    _, insert_client, sample_client, stats = make_node(ros, tmp_path, max_sample_sequences=8, error_buffer=1000.0)
    assert all(call_insert(ros, insert_client, chunk_msg(episode, i)).ok for i in (0, 1, 2))
    before = counters(ros, stats)["limiter_diff"]
    huge = ros.call(sample_client, SampleBatch.Request(batch_size=60, sequence_length=1))   # within the byte cap
    assert not huge.ok and "max_sample_sequences 8" in huge.message, huge.message
    assert counters(ros, stats)["limiter_diff"] == before
    assert ros.call(sample_client, SampleBatch.Request(batch_size=8, sequence_length=1)).ok


# ---- the demo pool is the owner's --------------------------------------------------------------------------------
def demo_chunk(ep, actor: str, index: int = 0, episode_id: int = 3):
    a, b = (0, 4, 8, 12)[index:index + 2]
    return episode_to_chunk(piece(ep, a, b), actor_id=actor, episode_id=episode_id, chunk_index=index,
                            last_chunk=index == 2, demo=True)


def test_by_default_no_client_inserts_into_the_demo_pool(ros, tmp_path, episode):
    """Any client could: the pool the BC loss imitates is the replay owner's (its demo_store loader fills it)."""
    _, insert_client, _, stats = make_node(ros, tmp_path)
    assert_refused_and_nothing_stored(ros, insert_client, stats, tmp_path, demo_chunk(episode, "pair0"),
                                      "actor_id 'pair0' may not insert into the demo pool")
    assert call_insert(ros, insert_client, chunk_msg(episode, 0)).ok   # the same steps as online data are fine


def test_demo_pool_inserts_only_from_the_actor_ids_the_owner_names(ros, tmp_path, episode):
    node, insert_client, _, stats = make_node(ros, tmp_path, demo_insert_actor_ids=["expert_loader"])
    assert_refused_and_nothing_stored(ros, insert_client, stats, tmp_path, demo_chunk(episode, "pair0"),
                                      "may not insert into the demo pool")
    assert all(call_insert(ros, insert_client, demo_chunk(episode, "expert_loader", i)).ok for i in (0, 1, 2))
    assert [e["pool"] for e in node.replay.episodes] == ["demo"]


# ---- integers are range-checked before a message is built --------------------------------------------------------
def test_integer_fields_outside_their_ros_type_are_refused_before_a_message_is_built(episode):
    """rclpy stores chunk_index = 2**32 without a word and the wire carries 0: chunk 0 of the same episode."""
    ep = piece(episode, 0, 4)
    for kwargs, field in (({"chunk_index": 2**32}, "chunk_index: 4294967296 is outside uint32"),
                          ({"chunk_index": -1}, "chunk_index: -1 is outside uint32"),
                          ({"episode_id": 2**64}, "episode_id: 18446744073709551616 is outside uint64"),
                          ({"chunk_index": 1.5}, "chunk_index: expected an integer")):
        with pytest.raises(ValueError, match=field):
            episode_to_chunk(ep, **{"actor_id": "pair0", "episode_id": 1, **kwargs})
    with pytest.raises(ValueError, match="seed: .* is outside int64"):
        episode_to_chunk(piece(episode, 0, 4, seed=2**63), actor_id="pair0", episode_id=1)
    with pytest.raises(ValueError, match="step_id: -1 is outside uint64"):
        action_to_msg(np.zeros(4), episode_id=1, step_id=-1)
    images = {v: episode.images[0, i] for i, v in enumerate(episode.view_names)}
    with pytest.raises(ValueError, match="episode_id: 18446744073709551616 is outside uint64"):
        observation_to_msg(images=images, joint_names=[f"j{i}" for i in range(9)], joint_pos=episode.joint_pos[0],
                           joint_vel=episode.joint_vel[0], gripper_opening_m=0.04, gripper_open=True, state={},
                           episode_id=2**64, step_id=0, task="phone_on_base")
    edge = episode_to_chunk(ep, actor_id="pair0", episode_id=2**64 - 1, chunk_index=2**32 - 1)
    assert (edge.episode_id, edge.chunk_index) == (2**64 - 1, 2**32 - 1)
    assert codec.int_field(np.int64(7), "uint32", "x") == 7
