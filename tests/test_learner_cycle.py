"""graph/learner_cycle.py: the graph learner's cycle against a fake replay and a fake clock (no ROS), on the tiny
agent preset."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from tests.agent_batches import make_batch, tiny_config
from robohorizon_nodes.config import load_section
from robohorizon_nodes.graph.learner_cycle import CHECKPOINT, LearnerCycle
from robohorizon_nodes.graph.policy_versions import VERSIONS_FILE


class Clock:
    def __init__(self):
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


class FakeReplay:
    """The sample service: requests recorded, one reply per ``deliver``; ``online`` is the replay's env-step count."""

    def __init__(self):
        self.idle = True
        self.requests: list[tuple[int, int, bool]] = []
        self.online = 0
        self._reply = None

    def ready(self) -> bool:
        return True

    def send(self, batch_size: int, seq_len: int, demo_only: bool) -> None:
        assert self.idle, "a second request while one is in flight"
        self.requests.append((batch_size, seq_len, demo_only))
        self.idle = False

    def deliver(self, seed: int = 0) -> None:
        assert not self.idle, "nothing was asked for"
        self._reply = (make_batch(batch=2, steps=6, seed=seed), self.online)

    def poll(self):
        reply, self._reply = self._reply, None
        if reply is not None:
            self.idle = True
        return reply


def configs(**train):
    agent = tiny_config()
    base = {"pretrain_updates": 2, "train_ratio": 4, "graph_publish_every": 2, "checkpoint_every": 1000}
    return agent, load_section("train", preset="tiny", overrides={**base, **train})


def make_cycle(tmp_path, replay, clock, emitted, **train):
    agent, train_cfg = configs(**train)
    return LearnerCycle(agent, train_cfg, tmp_path, replay, lambda bundle, v: emitted.append((v, bundle)),
                        wait_poll_s=0.5, clock=clock)


def drive(cycle, replay, clock, updates: int, max_ticks: int = 200) -> None:
    """Tick, answering every request, until the learner has ``updates`` update calls."""
    for i in range(max_ticks):
        if cycle.calls >= updates:
            return
        cycle.tick()
        if not replay.idle:
            replay.deliver(seed=i)
        clock.t += 0.1
    raise AssertionError(f"{cycle.calls} updates after {max_ticks} ticks, wanted {updates}")


def test_demo_only_requests_for_the_pretrain_updates_then_mixed(tmp_path):
    replay, clock, emitted = FakeReplay(), Clock(), []
    cycle = make_cycle(tmp_path, replay, clock, emitted)
    replay.online = 1000                     # plenty of env steps: only the demo-only flag changes
    drive(cycle, replay, clock, 4)
    flags = [demo for _, _, demo in replay.requests]
    assert flags[:2] == [True, True] and not any(flags[2:]), flags
    agent = tiny_config()
    assert replay.requests[0][:2] == (agent.batch_size, agent.seq_len)


def test_after_pretraining_updates_wait_for_train_ratio_env_steps(tmp_path):
    replay, clock, emitted = FakeReplay(), Clock(), []
    cycle = make_cycle(tmp_path, replay, clock, emitted)
    drive(cycle, replay, clock, 2)           # the demo-only updates need no env steps
    for _ in range(50):                      # no env steps: the third update must not happen
        cycle.tick()
        if not replay.idle:
            replay.deliver()
        clock.t += 0.1
    assert cycle.calls == 2
    replay.online = 4                        # one update's worth (train_ratio 4)
    drive(cycle, replay, clock, 3)
    for _ in range(50):
        cycle.tick()
        if not replay.idle:
            replay.deliver()
        clock.t += 0.1
    assert cycle.calls == 3 and cycle.env_steps == 4


def test_a_waiting_batch_is_refreshed_every_wait_poll_s_for_its_env_step_count(tmp_path):
    replay, clock, emitted = FakeReplay(), Clock(), []
    cycle = make_cycle(tmp_path, replay, clock, emitted)
    drive(cycle, replay, clock, 2)
    cycle.tick()
    if not replay.idle:
        replay.deliver()
    cycle.tick()                             # the prefetched batch arrives: too early for its update
    before = len(replay.requests)
    cycle.tick()
    assert len(replay.requests) == before, "asked again before wait_poll_s"
    clock.t += 0.6
    cycle.tick()
    assert len(replay.requests) == before + 1, "no fresh request after wait_poll_s"


def test_publishes_every_n_updates_with_checkpoint_and_version_log_first(tmp_path):
    replay, clock, emitted = FakeReplay(), Clock(), []
    seen = []

    def emit(bundle, version):
        # at the moment a version goes out, its checkpoint and its log line are already on disk
        log = [json.loads(line) for line in (tmp_path / VERSIONS_FILE).read_text().splitlines()]
        seen.append(((tmp_path / CHECKPOINT).is_file(), log[-1]["version"], log[-1]["updates"]))
        emitted.append((version, bundle))

    agent, train_cfg = configs()
    replay.online = 1000
    cycle = LearnerCycle(agent, train_cfg, tmp_path, replay, emit, wait_poll_s=0.5, clock=clock)
    drive(cycle, replay, clock, 6)
    assert [v for v, _ in emitted] == [1, 2, 3]
    assert seen == [(True, 1, 2), (True, 2, 4), (True, 3, 6)]
    assert emitted[0][1], "an empty bundle"


def test_a_restarted_cycle_resumes_and_publishes_at_once_with_a_newer_version(tmp_path, monkeypatch):
    replay, clock, emitted = FakeReplay(), Clock(), []
    replay.online = 1000
    cycle = make_cycle(tmp_path, replay, clock, emitted)
    drive(cycle, replay, clock, 4)
    cycle.close()
    first = cycle.learner.export_policy()

    emitted2, reads = [], []
    real_load = torch.load

    def counting_load(f, *args, **kwargs):
        reads.append(kwargs.get("map_location"))
        return real_load(f, *args, **kwargs)

    monkeypatch.setattr(torch, "load", counting_load)
    resumed = make_cycle(tmp_path, FakeReplay(), Clock(), emitted2)
    assert reads == ["cpu"], "the checkpoint must be read once, onto the CPU (it may come from a GPU learner)"
    monkeypatch.undo()
    assert resumed.calls == 4 and resumed.env_steps == 1000
    assert [v for v, _ in emitted2] == [3], "the resumed learner's weights must go out at once, as a new version"
    assert emitted2[0][1]["sha256"] == first["sha256"], "the resumed weights are not the saved ones"


def test_publishing_is_held_back_while_the_version_log_is_ahead(tmp_path):
    replay, clock, emitted = FakeReplay(), Clock(), []
    replay.online = 1000
    cycle = make_cycle(tmp_path, replay, clock, emitted)
    drive(cycle, replay, clock, 4)           # versions 1 (2 updates) and 2 (4 updates)
    (tmp_path / CHECKPOINT).unlink()         # the checkpoint is lost; the version log stays

    emitted2 = []
    replay2, clock2 = FakeReplay(), Clock()
    replay2.online = 1000
    fresh = make_cycle(tmp_path, replay2, clock2, emitted2)
    assert fresh.calls == 0 and fresh.env_steps == 1000, "the log's env steps are a floor for the replay's count"
    drive(fresh, replay2, clock2, 3)
    assert emitted2 == [], "published weights older than a version already out"
    drive(fresh, replay2, clock2, 4)         # back at the newest version's update count
    assert [v for v, _ in emitted2] == [3]


def test_refused_batches_change_nothing(tmp_path):
    replay, clock, emitted = FakeReplay(), Clock(), []
    cycle = make_cycle(tmp_path, replay, clock, emitted)
    cycle.tick()
    bad = make_batch(batch=2, steps=6)
    bad["feat"][0, 0, 0, 0] = np.nan
    replay._reply = (bad, 0)
    cycle.tick()
    assert cycle.calls == 0 and emitted == []
    replay.online = 1000
    drive(cycle, replay, clock, 2)           # the next good batches are used as usual
    assert cycle.calls == 2 and [v for v, _ in emitted] == [1]


def test_bad_settings_are_refused(tmp_path):
    agent, train_cfg = configs()
    with pytest.raises(ValueError, match="wait_poll_s"):
        LearnerCycle(agent, train_cfg, tmp_path, FakeReplay(), lambda b, v: None, wait_poll_s=0)
