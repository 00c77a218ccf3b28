"""ChunkSender against a scripted replay service: a rate-limited refusal is back-pressure (kept, retried, no new
episode) and never drops a chunk, and so is no acknowledgement for pause_unacked_chunks chunks (the replay away);
any other refusal is retried max_refusals times, then dropped with its reason."""

from __future__ import annotations

import time

import numpy as np
from rclpy.node import Node

from robohorizon_msgs.srv import InsertChunk
from robohorizon_nodes import graph_names
from robohorizon_nodes.graph.chunk_spool import ChunkSpool
from robohorizon_nodes.ros.chunk_sender import ChunkSender
from tests.test_data_replay import make_episode

SERVICE = "/robohorizon/test_replay/insert"


class ScriptedReplay(Node):
    """Answers inserts with the scripted (ok, message) replies in order, then ok; records every key it saw."""

    def __init__(self, context, replies):
        super().__init__("test_replay", namespace=graph_names.DEFAULT_NAMESPACE, context=context)
        self.replies, self.seen, self.times = list(replies), [], []
        self.create_service(InsertChunk, SERVICE, self.on_insert)

    def on_insert(self, req, res):
        self.seen.append((req.chunk.episode_id, req.chunk.chunk_index))
        self.times.append(time.monotonic())
        res.ok, res.message = self.replies.pop(0) if self.replies else (True, "stored")
        return res


def make_sender(ros, tmp_path, replies, initial_s=0.05, max_s=0.05):
    replay = ros.add(ScriptedReplay(ros.context, replies))
    actor = ros.add(Node("test_actor", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
    sender = ChunkSender(actor, ChunkSpool(tmp_path / "spool", 1 << 26, 100), "pair0", chunk_steps=4,
                         deadline_s=5.0, service=SERVICE)
    sender.insert.backoff.initial_s, sender.insert.backoff.max_s = initial_s, max_s  # fast retries in the test
    return replay, sender


def pump_until(ros, sender, predicate, timeout_s=20.0, what="condition"):
    ros.spin_until(lambda: (sender.pump(), predicate())[1], timeout_s, what)


def test_rate_limited_chunks_are_held_and_signalled_never_dropped(ros, tmp_path):
    limited = [(False, "rate limited: 12 inserts for 0 samples; 4 more would exceed the error buffer")] * 6
    replay, sender = make_sender(ros, tmp_path, limited)
    sender.ship(make_episode(8, tag=1), episode_id=7)  # two chunks
    pump_until(ros, sender, lambda: sender.backpressure, what="back-pressure")
    assert len(sender.spool) == 2
    pump_until(ros, sender, lambda: sender.acked == 1, what="the first chunk acknowledged")
    assert sender.backpressure, "released while a chunk of the episode is still waiting in the spool"
    pump_until(ros, sender, lambda: sender.acked == 2, what="both chunks acknowledged")
    assert not sender.backpressure and sender.refused == 0 and sender.rate_limited == 6
    assert replay.seen[-2:] == [(7, 0), (7, 1)] and len(sender.spool) == 0


def test_rate_limited_retries_back_off_further_each_time(ros, tmp_path):
    """A waiting actor must not resend its multi-MB chunk at the initial delay (measured: 5 resends/s per actor
    when every refusal restarted the backoff)."""
    limited = [(False, "rate limited: 12 inserts for 0 samples")] * 5
    replay, sender = make_sender(ros, tmp_path, limited, initial_s=0.05, max_s=0.8)
    sender.ship(make_episode(4, tag=1), episode_id=1)
    pump_until(ros, sender, lambda: sender.acked == 1, what="the chunk acknowledged")
    gaps = np.diff(replay.times)  # after refusals 1..5: ~0.05, 0.1, 0.2, 0.4, 0.8 s (x 0.75-1 jitter)
    assert len(gaps) == 5 and gaps[-1] > 4 * gaps[0] and gaps[-1] >= 0.5, gaps


def test_other_refusals_drop_the_chunk_after_max_refusals(ros, tmp_path):
    replay, sender = make_sender(ros, tmp_path, [(False, "Episode.reward: holds NaN or inf")] * 3)
    sender.ship(make_episode(4, tag=1), episode_id=3)
    pump_until(ros, sender, lambda: sender.refused == 1, what="the chunk dropped")
    assert len(sender.spool) == 0 and sender.acked == 0 and not sender.backpressure


def test_no_acknowledgement_for_pause_unacked_chunks_holds_new_episodes_until_the_replay_took_them_all(ros, tmp_path):
    actor = ros.add(Node("test_actor", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
    sender = ChunkSender(actor, ChunkSpool(tmp_path / "spool", 1 << 26, 100), "pair0", chunk_steps=4,
                         deadline_s=0.5, service=SERVICE, pause_unacked_chunks=5)
    sender.insert.backoff.initial_s = sender.insert.backoff.max_s = 0.05
    sender.ship(make_episode(8, tag=1), episode_id=1)                   # 2 chunks, no replay to take them
    sender.ship(make_episode(8, tag=2), episode_id=2)                   # 4
    pump_until(ros, sender, lambda: sender.insert.backoff.failures >= 2, what="two failed sends: no replay")
    assert not sender.backpressure                                      # 4 waiting: below the pause
    sender.ship(make_episode(8, tag=3), episode_id=3)                   # 6 >= 5
    assert sender.backpressure and sender.unacked_pauses == 1
    failures = sender.insert.backoff.failures
    pump_until(ros, sender, lambda: sender.insert.backoff.failures >= failures + 3, what="more failed sends")
    assert sender.backpressure and len(sender.spool) == 6 and sender.spool.dropped_total == 0

    replay = ros.add(ScriptedReplay(ros.context, []))                   # the replay comes back
    pump_until(ros, sender, lambda: sender.acked == 1, what="the first chunk acknowledged")
    assert sender.backpressure, "released while chunks still wait in the spool"
    pump_until(ros, sender, lambda: sender.acked == 6, what="every chunk acknowledged")
    assert not sender.backpressure and len(sender.spool) == 0 and sender.unacked_pauses == 1
    assert replay.seen == [(e, i) for e in (1, 2, 3) for i in (0, 1)]  # in spool order, each once


def test_a_restarted_actor_whose_spool_holds_pause_unacked_chunks_starts_held(ros, tmp_path):
    actor = ros.add(Node("test_actor", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
    first = ChunkSender(actor, ChunkSpool(tmp_path / "spool", 1 << 26, 100), "pair0", chunk_steps=4,
                        deadline_s=0.5, service=SERVICE, pause_unacked_chunks=4)
    first.ship(make_episode(12, tag=1), episode_id=1)                   # 3 chunks: below the pause
    assert not first.backpressure
    again = ChunkSender(actor, ChunkSpool(tmp_path / "spool", 1 << 26, 100), "pair0", chunk_steps=4,
                        deadline_s=0.5, service=SERVICE, pause_unacked_chunks=3)
    assert again.backpressure and len(again.spool) == 3
