"""A learner batch asked in equal parts (graph/split_sampler.py) and how many parts the message cap needs
(data/replay_config.py sample_parts)."""

import numpy as np
import pytest

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.replay_config import sample_batch_bytes, sample_parts
from robohorizon_nodes.graph.split_sampler import SplitSampler


class FakePort:
    """learner_cycle.py's sampler port: one request in flight; each reply's rows are numbered by request order."""

    def __init__(self, fail_requests=()):
        self.sent, self.inflight, self.fail_requests, self.steps = [], None, set(fail_requests), 0

    @property
    def idle(self):
        return self.inflight is None

    def ready(self):
        return True

    def send(self, batch_size, seq_len, demo_only):
        assert self.inflight is None, "a second request while one is in flight"
        self.sent.append((batch_size, seq_len, demo_only))
        self.inflight = len(self.sent) - 1

    def poll(self):
        if self.inflight is None:
            return None
        n, self.inflight = self.inflight, None
        if n in self.fail_requests:          # deadline passed or refused: the port gives up on it
            return None
        b, t, _ = self.sent[n]
        self.steps += 10
        return {"row": np.full((b, t), n), "is_demo": np.arange(b)[:, None].repeat(t, 1) < b // 4}, self.steps


def drain(sampler, limit=50):
    for _ in range(limit):
        reply = sampler.poll()
        if reply is not None:
            return reply
    raise AssertionError("no batch")


def test_a_batch_comes_back_whole_from_equal_parts_in_order():
    port = FakePort()
    sampler = SplitSampler(port, parts=3)
    sampler.send(12, 5, demo_only=True)
    assert not sampler.idle
    batch, steps = drain(sampler)
    assert port.sent == [(4, 5, True)] * 3
    assert batch["row"].shape == (12, 5)
    np.testing.assert_array_equal(batch["row"][:, 0], np.repeat([0, 1, 2], 4))
    assert batch["is_demo"][:, 0].sum() == 3 and steps == 30          # each part's demo share; the newest count
    assert sampler.idle and sampler.poll() is None


def test_a_part_the_port_gave_up_on_is_asked_again_and_the_others_are_kept():
    port = FakePort(fail_requests={1})
    sampler = SplitSampler(port, parts=2)
    sampler.send(8, 3, demo_only=False)
    batch, _ = drain(sampler)
    assert len(port.sent) == 3 and batch["row"].shape == (8, 3)
    np.testing.assert_array_equal(np.unique(batch["row"][:, 0]), [0, 2])


def test_one_part_is_the_plain_port_and_a_batch_that_does_not_divide_is_refused():
    port = FakePort()
    sampler = SplitSampler(port, parts=1)
    sampler.send(6, 4, demo_only=False)
    batch, _ = drain(sampler)
    assert port.sent == [(6, 4, False)] and batch["row"].shape == (6, 4)
    with pytest.raises(ValueError, match="multiple"):
        SplitSampler(FakePort(), parts=4).send(6, 4, demo_only=False)
    with pytest.raises(ValueError):
        SplitSampler(FakePort(), parts=0)


def test_the_paper_presets_frame_batch_needs_six_parts_each_under_the_cap():
    replay = load_section("replay", preset="paper")
    agent = load_section("agent", preset="paper")
    whole = sample_batch_bytes(replay, agent.batch_size, agent.seq_len, None, serve_frames=True)
    assert whole > 4 * replay.max_message_bytes
    parts = sample_parts(replay, agent.batch_size, agent.seq_len, None, serve_frames=True)
    assert agent.batch_size % parts == 0
    assert sample_batch_bytes(replay, agent.batch_size // parts, agent.seq_len, None, True) <= replay.max_message_bytes
    assert parts == 6          # the smallest divisor of 48 that fits: 8 sequences of 6.9 MB
    assert sample_parts(replay, 16, 50, (16, 128)) == 1           # cached features: one request


def test_a_single_sequence_over_the_cap_is_refused_with_the_way_out():
    replay = load_section("replay", preset="paper")
    with pytest.raises(ValueError, match="one sequence of 500 steps.*seq_len"):
        sample_parts(replay, 48, 500, None, serve_frames=True)
