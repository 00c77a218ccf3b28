"""actor_node and learner_node in-process, one failure at a time: corrupted or foreign weights ignored (and the
get_weights fallback used), an observation with wrong image sizes rejected while the actor keeps serving, the
replay gone (the actor keeps stepping into a bounded spool, a restarted actor re-sends it, both catch up when the
replay returns), the learner gone (the actor acts on its last weights, takes the restarted learner's), a learner
killed and restarted (resumes its checkpoint, versions keep increasing), and a server that never answers."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import pytest
import torch
from rclpy.node import Node

from robohorizon_msgs.msg import MultiViewObservation, PolicyWeights
from robohorizon_msgs.srv import GetWeights, Reset
from robohorizon_nodes import graph_names
from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.graph.policy_bundle import bundle_fields
from robohorizon_nodes.ros import convert, qos
from tests.graph_fixtures import RESOLUTION, expert_demo, make_learner, make_pair, make_replay, params


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def tiny_bundle(version: int, **cfg_changes) -> PolicyWeights:
    from robohorizon_nodes.act.learner import Learner
    from robohorizon_nodes.config import load_section

    cfg = dataclasses.replace(load_section("agent", preset="tiny"), **cfg_changes)
    learner = Learner(cfg, (16, 128), seed=version)   # the random:0 encoder at 64 px
    return convert.fill_message(PolicyWeights(), bundle_fields(learner.export_policy(), version, cfg))


def kill(ros, node) -> None:
    """Remove ``node`` as a crash would: no close(), so nothing is flushed or checkpointed on the way out."""
    ros.nodes.remove(node)
    ros.executor.remove_node(node)
    node.destroy_node()


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 1e6


def test_corrupted_or_foreign_weights_are_ignored_and_get_weights_is_the_fallback(ros, tmp_path):
    _, _, actor = make_pair(ros, 0, tmp_path, mode="eval")
    peer = ros.add(Node("weights_peer", namespace="/robohorizon", context=ros.context))
    pub = peer.create_publisher(PolicyWeights, graph_names.POLICY, qos.LATCHED)
    corrupted = tiny_bundle(5)
    corrupted.sha256 = "0" * 64
    pub.publish(corrupted)
    ros.spin_until(lambda: actor.weights.ignored >= 1, timeout_s=30, what="the corrupted weights refused")
    pub.publish(tiny_bundle(6, deter=64))                                   # another agent config
    ros.spin_until(lambda: actor.weights.ignored >= 2, timeout_s=30, what="the foreign weights refused")
    first = actor.counts["episodes"]
    ros.spin_until(lambda: actor.counts["episodes"] >= first + 1, timeout_s=60, what="an episode on old weights")
    assert actor.weights.version == 0 and actor.weights.pending is None

    good = tiny_bundle(7)                           # offered only by the get_weights service
    peer.create_service(GetWeights, graph_names.LEARNER_GET_WEIGHTS,
                        lambda req, res: setattr(res, "ok", req.min_version <= 7) or
                        setattr(res, "weights", good) or res)
    ros.spin_until(lambda: actor.weights.version == 7, timeout_s=60, what="weights 7 from get_weights")
    assert actor.counts["episodes"] >= first + 1 and actor.counts["rejected_observations"] == 0


def test_an_observation_with_wrong_image_sizes_is_rejected_and_the_actor_keeps_serving(ros, tmp_path):
    from robohorizon_nodes.nodes.actor_node import ActorNode

    demo = expert_demo(0)
    ns = graph_names.pair_namespace(3)
    peer = ros.add(Node("fake_driver", namespace=ns, context=ros.context))
    obs_pub = peer.create_publisher(MultiViewObservation, graph_names.OBSERVATION_TOPIC, qos.LOCKSTEP)
    actions = []
    peer.create_subscription(convert.Action, graph_names.ACTION_TOPIC, actions.append, qos.LOCKSTEP)
    resets = []

    def on_reset(request, response):
        resets.append(request.seed)
        px = RESOLUTION // 2 if len(resets) == 1 else RESOLUTION     # the first episode comes at the wrong size
        response.ok = True
        response.observation = convert.observation_to_msg(
            images={v: demo.images[0, i, :px, :px] for i, v in enumerate(VIEW_NAMES)},
            joint_names=[f"j{i}" for i in range(demo.joint_pos.shape[1])], joint_pos=demo.joint_pos[0],
            joint_vel=demo.joint_vel[0], gripper_opening_m=float(demo.gripper_opening_m[0]), gripper_open=True,
            state=demo.state_dict(0), episode_id=len(resets), step_id=0, task=demo.task)
        obs_pub.publish(response.observation)
        return response

    peer.create_service(Reset, graph_names.RESET_SERVICE, on_reset)
    actor = ros.add(ActorNode(context=ros.context, namespace=ns, parameter_overrides=params(
        mae_run="random:0", run_dir=str(tmp_path / "actors"), preset="tiny", mode="eval",
        step_timeout_s=0.2, **{"sim.resolution": RESOLUTION})))
    ros.spin_until(lambda: len(actions) >= 1, timeout_s=60, what="an action for the second, well-sized reset")
    assert actor.counts["rejected_observations"] == 1 and len(resets) == 2 and actions[0].episode_id == 2
    assert actor.counts["abandoned"] == 1                                  # the bad episode, not the node


def test_replay_gone_actor_spools_boundedly_restarts_and_catches_up(ros, tmp_path):
    sim, _, actor = make_pair(ros, 0, tmp_path, spool_max_chunks=9, service_deadline_s=1.0, pause_unacked_chunks=0)
    ros.spin_until(lambda: actor.counts["episodes"] >= 4, timeout_s=120, what="4 episodes with no replay")
    rss_start = rss_mb()
    ros.spin_until(lambda: actor.counts["episodes"] >= 16, timeout_s=300, what="12 more episodes with no replay")
    growth = rss_mb() - rss_start
    spool = actor.sender.spool
    print(f"replay gone: {actor.counts}, spool {len(spool)} chunks {spool.bytes_used / 1e6:.2f} MB, "
          f"dropped {spool.dropped_total}, RSS growth over 12 episodes {growth:.1f} MB")
    assert len(spool) <= 9 and spool.dropped_total >= 3 * 16 - 9 - 3
    assert growth < 3.0   # measured 0.0-0.1 MB; keeping each episode and its chunks in memory (planted): 6.6 MB
    assert actor.sender.insert.backoff.failures > 0

    kill(ros, actor)                                                       # the actor crashes as well
    actor = make_pair_actor_again(ros, tmp_path)
    waiting = set(actor.sender.spool.pending())
    assert len(waiting) >= 6                                                # re-read from disk
    replay = make_replay(ros, tmp_path, demos=0).replay
    ros.spin_until(lambda: not waiting & set(actor.sender.spool.pending()), timeout_s=60,
                   what="the spooled chunks acknowledged")
    keys = {tuple(json.loads(e["key"])) for e in replay.episodes}
    spooled_episodes = {("pair0", int(k.split("/")[1])) for k in waiting}
    complete = {e for e in spooled_episodes if all(f"pair0/{e[1]}/{i}" in waiting for i in range(3))}
    assert complete <= keys and len(complete) >= 2
    ids_before = max(e[1] for e in spooled_episodes)
    ros.spin_until(lambda: len(replay) > len(keys), timeout_s=60, what="a new episode from the restarted actor")
    newest = max(tuple(json.loads(e["key"]))[1] for e in replay.episodes)
    assert newest > ids_before                                              # episode ids never reused


def test_replay_gone_actor_stops_collecting_at_pause_unacked_chunks_and_resumes_once_the_replay_took_them(ros,
                                                                                                         tmp_path):
    sim, _, actor = make_pair(ros, 0, tmp_path, pause_unacked_chunks=5, service_deadline_s=1.0)
    ros.spin_until(lambda: actor.sender.backpressure, timeout_s=180, what="the hold with no replay")
    held_at, failures = actor.episode_ids.value, actor.sender.insert.backoff.failures
    assert len(actor.sender.spool) >= 5 and actor.counts["episodes"] == held_at      # 20-step episodes, 3 chunks each
    ros.spin_until(lambda: actor.sender.insert.backoff.failures >= failures + 3, timeout_s=120,
                   what="three more failed sends")
    assert actor.episode_ids.value == held_at and actor.state == "reset"               # no new episode started
    assert actor.sender.spool.dropped_total == 0

    replay = make_replay(ros, tmp_path, demos=0).replay
    ros.spin_until(lambda: actor.episode_ids.value > held_at, timeout_s=120, what="collection resumed")
    assert len(replay) == held_at and len(actor.sender.spool) == 0 and not actor.sender.backpressure


def make_pair_actor_again(ros, tmp_path):
    from robohorizon_nodes.nodes.actor_node import ActorNode

    return ros.add(ActorNode(context=ros.context, namespace=graph_names.pair_namespace(0), parameter_overrides=params(
        mae_run="random:0", run_dir=str(tmp_path / "actors"), task="phone_on_base", preset="tiny",
        chunk_steps=8, spool_max_chunks=9, service_deadline_s=1.0, pause_unacked_chunks=0,
        **{"sim.resolution": RESOLUTION})))


def test_a_killed_learner_resumes_from_its_checkpoint_and_versions_keep_increasing(ros, tmp_path):
    make_replay(ros, tmp_path, demos=1)
    learner = make_learner(ros, tmp_path, **{"train.pretrain_updates": 40, "train.checkpoint_every": 8,
                                             "train.graph_publish_every": 3})
    ros.spin_until(lambda: learner.calls >= 20, timeout_s=120, what="20 demo-only updates")
    published, calls = learner.latest.version, learner.calls
    kill(ros, learner)
    checkpointed = torch.load(tmp_path / "learner" / "learner.pt", weights_only=False)
    newest = version_lines(tmp_path)[-1]
    assert newest["version"] == published and checkpointed["updates"] == newest["updates"] <= calls  # before publish

    again = make_learner(ros, tmp_path, **{"train.pretrain_updates": 40, "train.checkpoint_every": 8,
                                           "train.graph_publish_every": 3})
    assert again.calls == checkpointed["updates"] and again.latest.version == published + 1
    got = []
    peer = ros.add(Node("late_actor", namespace="/robohorizon", context=ros.context))
    peer.create_subscription(PolicyWeights, graph_names.POLICY, lambda m: got.append(m.version), qos.LATCHED)
    ros.spin_until(lambda: again.calls >= calls + 6 and len(got) >= 2, timeout_s=120, what="updates after resume")
    assert got[0] > published and got == sorted(set(got))


def version_lines(tmp_path) -> list[dict]:
    from robohorizon_nodes.graph.policy_versions import VERSIONS_FILE

    return [json.loads(line) for line in (tmp_path / "learner" / VERSIONS_FILE).read_text().splitlines()]


class Killed(Exception):
    """kill -9 inside a file write, as seen from the test: the write stops half way and nothing after it runs."""


def test_a_learner_killed_while_writing_a_checkpoint_never_maps_a_newer_version_to_fewer_updates(ros, tmp_path,
                                                                                               monkeypatch):
    from robohorizon_nodes.graph import learner_cycle

    make_replay(ros, tmp_path, demos=1)
    settings = {"train.pretrain_updates": 40, "train.checkpoint_every": 4, "train.graph_publish_every": 3}
    learner = make_learner(ros, tmp_path, **settings)
    real_save, saves = learner_cycle.atomic_torch_save, []

    def save_then_die_in_the_second(state, path):
        saves.append(int(state["updates"]))
        if len(saves) == 2:
            Path(path).with_name(f".{Path(path).name}.tmp999").write_bytes(b"half a checkpoint")
            raise Killed(f"killed while writing the checkpoint at {state['updates']} updates")
        real_save(state, path)

    monkeypatch.setattr(learner_cycle, "atomic_torch_save", save_then_die_in_the_second)
    with pytest.raises(Killed):
        ros.spin_until(lambda: False, timeout_s=300, what="the second checkpoint write")
    monkeypatch.undo()
    kill(ros, learner)
    before = version_lines(tmp_path)
    checkpointed = torch.load(tmp_path / "learner" / "learner.pt", weights_only=False)["updates"]
    assert checkpointed == saves[0] and before[-1]["updates"] <= checkpointed   # what was published is on disk

    again = make_learner(ros, tmp_path, **settings)
    assert again.calls == checkpointed
    ros.spin_until(lambda: len(version_lines(tmp_path)) >= len(before) + 3, timeout_s=300,
                   what="three versions from the resumed learner")
    lines = version_lines(tmp_path)
    assert [line["version"] for line in lines] == sorted({line["version"] for line in lines})
    for older, newer in zip(lines, lines[1:]):
        assert newer["updates"] >= older["updates"] and newer["env_steps"] >= older["env_steps"], lines


def test_the_update_ratio_follows_online_steps_inserted_through_eviction(ros, tmp_path):
    """replay_steps falls under eviction (and counts demos); the learner's clock is the replay's monotonic count."""
    from robohorizon_msgs.srv import InsertChunk
    from tests.test_data_replay_chunks import piece

    demo = expert_demo(0)
    replay = make_replay(ros, tmp_path, demos=1, capacity_steps=len(demo) + 40).replay
    learner = make_learner(ros, tmp_path, **{"train.pretrain_updates": 2, "train.train_ratio": 4})
    ros.spin_until(lambda: learner.calls >= 2, timeout_s=120, what="the demo-only updates")
    ros.spin_for(3.0)
    assert learner.calls == 2                                   # no online steps yet: the learner waits
    peer = ros.add(Node("online_actor", namespace="/robohorizon", context=ros.context))
    insert = peer.create_client(InsertChunk, graph_names.REPLAY_INSERT)
    for episode_id in range(4):                                 # 4 x 20 online steps; the replay keeps 40 of them
        chunk = convert.episode_to_chunk(piece(demo, 0, 20), actor_id="a0", episode_id=episode_id, last_chunk=True)
        assert ros.call(insert, InsertChunk.Request(chunk=chunk), timeout_s=30).ok
    assert replay.num_steps("online") == 40 and replay.online_steps_inserted == 80
    ros.spin_until(lambda: learner.calls >= 2 + 80 // 4, timeout_s=180, what="one update per 4 online steps")
    ros.spin_for(3.0)
    assert learner.calls == 22 and learner.env_steps == 80      # and no more than the ratio allows


def test_a_call_to_a_server_that_never_answers_times_out_and_is_retried_with_backoff(ros):
    from robohorizon_msgs.srv import InsertChunk
    from robohorizon_nodes.graph.backoff import Backoff
    from robohorizon_nodes.ros.service_call import DeadlineCall

    # the server exists in the graph but its node is never spun: requests are received by nobody (a hung peer)
    hung = Node("replay_node", namespace="/robohorizon", context=ros.context)
    hung.create_service(InsertChunk, graph_names.REPLAY_INSERT_SERVICE, lambda req, res: res)
    client_node = ros.add(Node("caller", namespace="/robohorizon", context=ros.context))
    call = DeadlineCall(client_node, InsertChunk, graph_names.REPLAY_INSERT, deadline_s=0.2,
                        backoff=Backoff(initial_s=0.1, max_s=0.4, jitter=0.0))
    ros.spin_until(call.client.service_is_ready, timeout_s=10, what="the hung server discovered")
    t0 = time.monotonic()
    while call.timeouts < 3:
        if call.idle and call.ready():
            call.send(InsertChunk.Request())
        assert call.poll() is None
        ros.spin_for(0.01)
        assert time.monotonic() - t0 < 10, "the call waited past its deadline"
    assert call.calls == 3 and call.backoff.failures == 3 and call.backoff.delay_s() == 0.4
    hung.destroy_node()


def test_learner_gone_actor_keeps_acting_on_its_last_weights_and_catches_up(ros, tmp_path):
    make_replay(ros, tmp_path, demos=1)
    learner = make_learner(ros, tmp_path, **{"train.checkpoint_every": 4})
    _, _, actor = make_pair(ros, 0, tmp_path)
    ros.spin_until(lambda: actor.weights.version >= 2, timeout_s=120, what="weights from the learner")
    kill(ros, learner)
    # the last version the learner published may still be queued for the actor when the learner dies (measured
    # under load: version 4 arrived after a kill at 3); nothing newer can come
    held, episodes = learner.versions.value, actor.counts["episodes"]
    ros.spin_until(lambda: actor.counts["episodes"] >= episodes + 3, timeout_s=120, what="3 episodes, no learner")
    assert 2 <= actor.weights.version <= held                            # acting on the last weights it had
    make_learner(ros, tmp_path, **{"train.checkpoint_every": 4})          # resumes, publishes a newer version
    ros.spin_until(lambda: actor.weights.version > held, timeout_s=120, what="the restarted learner's weights")
    assert actor.counts["no_rewards"] == 0 and actor.counts["abandoned"] == 0
