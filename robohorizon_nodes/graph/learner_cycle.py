"""The graph learner's cycle (paper §3.4-3.5) without ROS: which batch to ask the replay for, when to update on it
(the same ``UpdateSchedule`` as the one-process loop), when to publish a policy version and when to checkpoint,
so ``learner_node`` is a timer, a sample client, a publisher and a service around it.

    cycle = LearnerCycle(agent_cfg, train_cfg, run_dir, sampler, emit, wait_poll_s=0.5, log_every_s=10, log=log)
    # agent.mae_online: load_mae=a function returning the pretrained KMVMAE, trained from then on (the batches
    # carry frames, not features); called once, at construction, and only without a checkpoint: a resumed learner
    # has its own MAE in learner.pt
    cycle.tick()          # from a timer: take a reply, keep one request in flight, update when the schedule allows
    cycle.close()         # the last checkpoint

Ports (duck-typed, so the node hands in its ROS pieces):
    sampler.idle / sampler.ready() / sampler.send(batch_size, seq_len, demo_only)
    sampler.poll() -> (batch, online_steps_inserted) | None   (a refused or malformed reply: the port backs off, None)
    emit(bundle, version)                                      (publish the policy weights of that version)

One request is always in flight while the learner updates on the previous batch (prefetch); a batch that arrives
before the schedule allows its update waits, and a fresh one is asked for every ``wait_poll_s`` (its env-step count
may be the one that allows it). Env steps are the replies' ``online_steps_inserted``. Every
``train.graph_publish_every`` updates a version goes out: checkpoint first, then the version log line, then
``emit`` (graph/policy_versions.py says why in that order). A version log ahead of this learner (its checkpoint
lost) holds publishing back until the update count passes it. Checkpoint: ``run_dir/learner.pt`` (model,
optimisers, RNG states, counters) every ``train.checkpoint_every`` updates, before every publish and on close;
a cycle started on a run directory with one resumes from it and publishes its weights at once.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

from robohorizon_nodes.act.learner import Learner, read_checkpoint
from robohorizon_nodes.data.atomic import atomic_torch_save
from robohorizon_nodes.graph.durable_counter import DurableCounter
from robohorizon_nodes.graph.policy_versions import VERSIONS_FILE, PolicyVersionLog
from robohorizon_nodes.train.update_schedule import UpdateSchedule

CHECKPOINT = "learner.pt"


class LearnerCycle:
    def __init__(self, agent_cfg, train_cfg, run_dir: str | Path, sampler, emit: Callable[[dict, int], None], *,
                 wait_poll_s: float = 0.5, log_every_s: float = 10.0, log=None,
                 clock: Callable[[], float] = time.monotonic, load_mae: Callable[[], object] | None = None):
        if wait_poll_s <= 0 or log_every_s <= 0:
            raise ValueError(f"wait_poll_s and log_every_s must be > 0, got {wait_poll_s}, {log_every_s}")
        if bool(agent_cfg.mae_online) != (load_mae is not None):
            raise ValueError("load_mae: the pretrained KMVMAE is needed exactly when agent.mae_online is set (the "
                             "learner keeps training it on the replay's frames)")
        self.mae = None
        self.agent_cfg, self.train_cfg, self.sampler, self.emit = agent_cfg, train_cfg, sampler, emit
        self.wait_poll_s, self.log_every_s, self.clock = float(wait_poll_s), float(log_every_s), clock
        self.log = log
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.schedule = UpdateSchedule(train_cfg.pretrain_updates, train_cfg.train_ratio)
        self.versions = DurableCounter(self.run_dir / "policy_version.json")
        self.version_log = PolicyVersionLog(self.run_dir / VERSIONS_FILE)
        self.learner: Learner | None = None
        self.env_steps = 0
        self.batch: dict | None = None      # the prefetched batch waiting for its update
        self.last_reply_t = 0.0
        self.published_version = 0
        self._last_checkpoint = 0
        self._held_back = False             # publishing withheld: the version log is ahead of this learner
        self.stats = {"wait_s": 0.0, "update_s": 0.0, "t": clock(), "updates": 0, "last_tick": None}
        if (self.run_dir / CHECKPOINT).is_file():
            state = read_checkpoint(self.run_dir / CHECKPOINT)   # one read feeds the learner and the counters
            self.learner = Learner.load(state, device=train_cfg.device, where=str(self.run_dir / CHECKPOINT))
            counters = state["graph"]
            self.env_steps = int(counters["env_steps"])
            self._last_checkpoint = self.calls
            self._info(f"resumed {self.run_dir / CHECKPOINT}: {self.calls} updates, env steps {self.env_steps}, "
                       f"last version {self.versions.value}")
        if self.learner is None and load_mae is not None:   # a fresh learner: read now, so a bad path fails here
            self.mae = load_mae()
        newest = self.version_log.newest()
        if newest is not None:   # the replay's count only grows: it was at least this when that version went out
            self.env_steps = max(self.env_steps, int(newest["env_steps"]))
        if self.learner is not None:
            self.publish()

    @property
    def calls(self) -> int:
        """Update calls so far (skipped non-finite ones too, as the one-process loop counts them)."""
        return 0 if self.learner is None else self.learner.updates + self.learner.skipped_updates

    def tick(self) -> None:
        now = self.clock()
        reply = self.sampler.poll()
        if reply is not None:
            self.last_reply_t = now
            self.batch, online_steps = reply
            self.env_steps = max(self.env_steps, int(online_steps))
        may = self.schedule.may_update(self.calls, self.env_steps)
        if self.sampler.idle and self.sampler.ready() and (
                self.batch is None or (not may and now - self.last_reply_t > self.wait_poll_s)):
            self._request(self.calls + (1 if self.batch is not None else 0))
        if self.batch is None or not may:
            if may and self.stats["last_tick"] is not None:
                self.stats["wait_s"] += now - self.stats["last_tick"]
            self.stats["last_tick"] = now
            return
        batch, self.batch = self.batch, None
        if self.sampler.idle and self.sampler.ready():  # prefetch: the next batch is on its way during the update
            self._request(self.calls + 1)
        self.update(batch)
        self.stats["last_tick"] = self.clock()

    def update(self, batch: dict) -> None:
        t0 = self.clock()
        if self.learner is None:    # features from the replay's cache, or (agent.mae_online) the MAE's own tokens
            feat_shape = batch["feat"].shape[2:] if self.mae is None else (self.mae.tokens, self.mae.cfg.width)
            self.learner = Learner(self.agent_cfg, feat_shape, self.train_cfg.seed, mae=self.mae,
                                   device=self.train_cfg.device)
            self.mae = None   # the learner owns it from here
        try:
            self.learner.update(batch)
        except ValueError as exc:  # a batch with NaN/inf: the learner changed nothing
            self._warn(f"batch refused by the learner: {exc}")
            return
        self.stats["update_s"] += self.clock() - t0
        self.stats["updates"] += 1
        if self.calls % self.train_cfg.graph_publish_every == 0:
            self.publish()
        if self.calls - self._last_checkpoint >= self.train_cfg.checkpoint_every:
            self.checkpoint()
        self._log_progress()

    def publish(self) -> None:
        ahead = self.version_log.ahead_of(self.calls)
        if ahead is not None:
            if not self._held_back:
                self._warn(f"not publishing: {self.calls} updates, behind version {ahead['version']} at "
                           f"{ahead['updates']} updates (its checkpoint is gone); publishing again once past it")
            self._held_back = True
            return
        self._held_back = False
        self.checkpoint()   # durable before the version can reach anyone (module docstring)
        bundle = self.learner.export_policy()
        version = self.versions.next()
        self.version_log.append(version, self.calls, self.env_steps)  # before it goes out (policy_versions.py)
        self.emit(bundle, version)
        self.published_version = version

    def checkpoint(self) -> None:
        if self.learner is None:
            return
        state = self.learner.state_dict()
        state["graph"] = {"env_steps": self.env_steps, "version": self.versions.value}
        atomic_torch_save(state, self.run_dir / CHECKPOINT)
        self._last_checkpoint = self.calls

    def close(self) -> None:
        self.checkpoint()

    def _request(self, updates_done: int) -> None:
        self.sampler.send(self.agent_cfg.batch_size, self.agent_cfg.seq_len, self.schedule.demo_only(updates_done))

    def _log_progress(self) -> None:
        s, now = self.stats, self.clock()
        if now - s["t"] < self.log_every_s:
            return
        busy = s["wait_s"] + s["update_s"]
        self._info(f"updates {self.calls} (+{s['updates']} in {now - s['t']:.0f} s), env steps {self.env_steps}, "
                   f"version {self.versions.value}, waiting for data {100 * s['wait_s'] / max(busy, 1e-9):.0f}% of "
                   f"the time")
        s.update(wait_s=0.0, update_s=0.0, t=now, updates=0)

    def _info(self, msg: str) -> None:
        if self.log is not None:
            self.log.info(msg)

    def _warn(self, msg: str) -> None:
        if self.log is not None:
            self.log.warning(msg)
