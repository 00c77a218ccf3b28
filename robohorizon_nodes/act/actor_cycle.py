"""The one actor loop (msgs/DRIVER_CONTRACT.md), without ROS: reset -> act on each observation -> finish, rewards
attached by step id, new weights between episodes. ``actor_node`` drives it from a timer and its topics; the
one-process Collector (train/collect.py) drives it synchronously over an in-process env. A fake driver and a fake
clock test it.

    cycle = ActorCycle(settings, encoder, policy, driver, weights, episode_ids, sender=sender, rounds=None, log=log)
    cycle.tick()                                    # from a timer: start, poll, resend, finish
    cycle.on_observation(episode_id, step_id, msg)  # the driver's observation k (decoded only when it is wanted)
    cycle.on_reward(episode_id, step_id, reward, stage, program_sha256)
    cycle.request(seed, explore)                    # with start_on_request: the next episode's seed and mode
    cycle.abandon(why)                              # give up the episode in flight

States: ``reset`` (no episode: start one when the driver's reset service takes a call, the weights are there if
``wait_for_weights``, the sender does not hold back, in evaluation rounds a round is due and, with
``start_on_request``, an episode was requested) -> ``resetting`` (the reset call in flight) -> ``step`` (each
wanted observation is encoded, acted on and answered; an action without an answer for ``step_timeout_s`` is resent
up to ``max_resends`` times, then the episode is abandoned) -> ``finish`` (the driver said done, or
``max_episode_steps``: wait up to ``reward_wait_s`` for the rewards still missing; an episode without all of them is
not shipped) -> ``reset``.

The ports are duck-typed so the node can hand in its ROS pieces unchanged:
    driver.idle / driver.ready() / driver.send_reset(task, seed) -> bool / driver.poll_reset() -> ResetReply | None
    driver.reset_failed(why) / driver.publish_action(action (4,) float64, episode_id, step_id)
    weights.version / weights.newest / weights.pending / weights.swap()     (ros/weights_follower.py)
    episode_ids.next() -> int                                               (graph/durable_counter.py)
    sender.pump() / sender.backpressure / sender.ship(episode, episode_id) / sender.spool (logged: len())
                                                                            (ros/chunk_sender.py)
    rounds.next_seed(newest, swap) / rounds.record(summary)                 (graph/eval_rounds.py)
    decode(msg) -> observation dict (data/codec.decode_observation's keys); ValueError for a bad one
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from typing import Any, Callable

import numpy as np

from robohorizon_nodes.act.control_step import act, encode_step
from robohorizon_nodes.data.episode import episode_summary, policy_views
from robohorizon_nodes.data.episode_recorder import EpisodeRecorder

STATES = ("reset", "resetting", "step", "finish")


@dataclasses.dataclass(frozen=True)
class CycleSettings:
    task: str
    resolution: int                 # the front image's side the encoder takes (the driver's sim.resolution)
    max_delta_m: float              # recorded in each episode's meta (the driver's action limit)
    actor_id: str = "actor"
    explore: bool = True            # train mode: sampled actions, episodes shipped; eval: mode actions
    seed_base: int = 1_000_000      # free episodes reset with seed_base + episode id
    max_episode_steps: int = 0      # 0: the driver decides when an episode is done
    reward_wait_s: float = 2.0
    step_timeout_s: float = 5.0
    swap_every_steps: int = 0       # 0: new weights only between episodes
    wait_for_weights: bool = False  # start no episode on the initial (untrained) weights
    max_resends: int = 3            # resent actions before an episode is given up (a lost message, not a gone driver)
    descriptions: tuple[str, ...] = ()   # the task's language descriptions, one per seed modulo their number
    start_on_request: bool = False  # start an episode only when request() names its seed and mode
    keep_features: bool = False     # keep each episode's front features, the final observation's too
                                    # (last_front_feat: the replay caches them instead of encoding again)
    extra_meta: dict = dataclasses.field(default_factory=dict)   # more keys for each episode's meta

    def __post_init__(self):
        for name in ("reward_wait_s", "step_timeout_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("max_episode_steps", "swap_every_steps", "max_resends"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")


@dataclasses.dataclass(frozen=True)
class ResetReply:
    ok: bool
    message: str = ""
    episode_id: int = -1            # the driver's episode id (observations and rewards carry it)
    observation: Any = None         # step 0, for ``decode``


@dataclasses.dataclass(frozen=True)
class _Reward:
    episode_id: int
    step_id: int
    reward: float
    stage: int
    program_sha256: str


class ActorCycle:
    def __init__(self, settings: CycleSettings, encoder: Callable[[np.ndarray], np.ndarray], policy, driver,
                 weights, episode_ids, *, decode: Callable[[Any], dict], sender=None, rounds=None, log=None,
                 clock: Callable[[], float] = time.monotonic):
        self.s, self.encoder, self.policy, self.driver = settings, encoder, policy, driver
        self.weights, self.episode_ids, self.decode = weights, episode_ids, decode
        self.sender, self.rounds, self.clock = sender, rounds, clock
        self.log = log if log is not None else _SilentLog()
        self.state = "reset"
        self.rec: EpisodeRecorder | None = None
        self.driver_episode = -1
        self._last_action: tuple[np.ndarray, int, int] | None = None   # (action, episode id, step id) to resend
        self._last_action_t = 0.0
        self.resends = 0
        self._finish_by = 0.0
        self.counts = {"episodes": 0, "steps": 0, "rejected_observations": 0, "abandoned": 0, "no_rewards": 0}
        self.returns: deque[float] = deque(maxlen=100)          # recent episode returns (bounded)
        self._early_rewards: deque[_Reward] = deque(maxlen=16)  # step 0's reward can beat the reset's reply
        self._explore = settings.explore
        self._requested: tuple[int, bool] | None = None
        self._feats: list[np.ndarray] = []
        self.last_front_feat: np.ndarray | None = None   # (T, N, D) with keep_features: the last shipped episode's

    def request(self, seed: int, explore: bool) -> None:
        """The next episode's seed and mode (``start_on_request``: no episode starts without one)."""
        if self.state != "reset":
            raise RuntimeError(f"request() while an episode is in state {self.state!r}")
        self._requested = (int(seed), bool(explore))

    def abandon(self, why: str) -> None:
        """Give up the episode in flight (nothing is shipped); the loop is back in ``reset``."""
        if self.state != "reset":
            self.log.warning(f"abandoning episode {self.rec.episode_id}: {why}")
            self.counts["abandoned"] += 1
            self.state = "reset"

    # ---- events ---------------------------------------------------------------------------------------------
    def tick(self) -> None:
        now = self.clock()
        if self.sender is not None:
            self.sender.pump()
        if self.state == "reset":
            self._maybe_start(now)
        elif self.state == "resetting":
            self._poll_reset()
        elif self.state == "step" and now - self._last_action_t > self.s.step_timeout_s:
            self._resend_or_abandon(now)
        elif self.state == "finish" and (not self.rec.missing_rewards() or now > self._finish_by):
            self._finish_episode()

    def wants(self, episode_id: int, step_id: int) -> bool:
        """Whether an observation with these ids is the next one (not a repeat, the reset's copy, another's)."""
        return self.state == "step" and episode_id == self.driver_episode and step_id == self.rec.next_step

    def on_observation(self, episode_id: int, step_id: int, msg: Any) -> None:
        if self.wants(episode_id, step_id):
            self._take_observation(msg)

    def on_reward(self, episode_id: int, step_id: int, reward: float, stage: int, program_sha256: str = "") -> None:
        if self.rec is not None and episode_id == self.driver_episode:
            self.rec.add_reward(step_id, reward, stage)
            self.rec.meta.setdefault("reward_program_sha256", program_sha256)
        elif episode_id > self.driver_episode:
            self._early_rewards.append(_Reward(episode_id, step_id, reward, stage, program_sha256))

    # ---- the states -----------------------------------------------------------------------------------------
    def _maybe_start(self, now: float) -> None:
        if not (self.driver.idle and self.driver.ready()):
            return
        if self.s.wait_for_weights and self.weights.version == 0 and self.weights.pending is None:
            return
        if self.sender is not None and self.sender.backpressure:
            return  # rate limited, or too much unacknowledged: no new episode yet (ros/chunk_sender.py)
        eval_seed = None if self.rounds is None else self.rounds.next_seed(self.weights.newest, self.weights.swap)
        if self.rounds is not None and eval_seed is None:
            return  # no evaluation due yet
        if self.s.start_on_request and self._requested is None:
            return
        if self.rounds is None:
            self.weights.swap()
        eid = self.episode_ids.next()
        seed = self.s.seed_base + eid if eval_seed is None else eval_seed
        self._explore = self.s.explore
        if self._requested is not None:
            (seed, self._explore), self._requested = self._requested, None
        self.rec = EpisodeRecorder(eid, seed, self._description(seed), meta={
            "source": "policy", "explore": self._explore, "actor_id": self.s.actor_id,
            "policy_version": self.weights.version, "max_delta_m": self.s.max_delta_m, **self.s.extra_meta})
        self._feats = []
        if self.driver.send_reset(self.s.task, seed):
            self.state, self._last_action, self._last_action_t = "resetting", None, now

    def _poll_reset(self) -> None:
        reply = self.driver.poll_reset()
        if reply is not None and reply.ok:
            self.policy.reset()
            self.driver_episode, self.state = int(reply.episode_id), "step"
            early = [r for r in self._early_rewards if r.episode_id == self.driver_episode]
            self._early_rewards.clear()
            for r in early:
                self.on_reward(r.episode_id, r.step_id, r.reward, r.stage, r.program_sha256)
            self._take_observation(reply.observation)
        elif reply is not None or self.driver.idle:   # refused, or the call was abandoned at its deadline
            if reply is not None:
                self.driver.reset_failed(f"reset refused: {reply.message}")
            self.state = "reset"

    def _resend_or_abandon(self, now: float) -> None:
        self.resends += 1
        if self.resends > self.s.max_resends or self._last_action is None:  # driver gone, or step 0 unusable
            self.abandon(f"no usable observation after {self.resends - 1} resent actions")
        else:  # a lost action or a lost observation: the driver answers a repeat with the current one
            self.driver.publish_action(*self._last_action)
            self._last_action_t = now

    def _take_observation(self, msg: Any) -> None:
        try:
            obs = self.decode(msg)
            for view in policy_views(self.encoder):
                image = obs["images"].get(view)
                if image is None or image.shape != (self.s.resolution, self.s.resolution, 3):
                    raise ValueError(f"{view} image {None if image is None else image.shape}, expected "
                                     f"{self.s.resolution} px square rgb8")
            self.rec.add_observation(obs)
        except ValueError as exc:
            self.counts["rejected_observations"] += 1
            self.log.warning(f"rejected observation of episode {self.driver_episode} at step {self.rec.next_step}: "
                             f"{exc}")
            return
        step = int(obs["step_id"])
        self.counts["steps"] += int(step > 0)
        if obs["done"] or (self.s.max_episode_steps > 0 and step >= self.s.max_episode_steps):
            if self.s.keep_features:   # the replay stores the last frame's features too
                self._feats.append(encode_step(self.encoder, obs["images"]))
            self.state, self._finish_by = "finish", self.clock() + self.s.reward_wait_s
            return
        if self.s.swap_every_steps > 0 and step > 0 and step % self.s.swap_every_steps == 0:
            self.weights.swap()
        feat = encode_step(self.encoder, obs["images"])
        if self.s.keep_features:
            self._feats.append(feat)
        action = act(self.policy, feat, self._explore, obs["joint_pos"], obs["gripper_opening_m"]).astype(np.float64)
        self.rec.set_action(step, action)
        self._last_action = (action, self.driver_episode, step)
        self.driver.publish_action(*self._last_action)
        self._last_action_t, self.resends = self.clock(), 0

    def _finish_episode(self) -> None:
        self.state = "reset"
        missing = self.rec.missing_rewards()
        if missing:
            self.counts["no_rewards"] += 1
            self.log.warning(f"episode {self.rec.episode_id}: no StepReward for {len(missing)} of {len(self.rec)} "
                             f"steps within {self.s.reward_wait_s} s (is reward_node running with an active "
                             f"program?); not shipped")
            return
        episode = self.rec.build()
        self.counts["episodes"] += 1
        if self.s.keep_features:
            self.last_front_feat, self._feats = np.stack(self._feats), []
        self.returns.append(float(episode.reward.sum()))
        if self.sender is not None:
            self.sender.ship(episode, self.rec.episode_id)
        row = None if self.rounds is None else self.rounds.record(episode_summary(episode))
        if row is not None:
            self.log.info(f"evaluation of policy version {row['policy_version']:.0f}: {row['episodes']:.0f} "
                          f"episodes, success {row['success_rate']:.2f}, return {row['return_mean']:.2f}")
        self.log.info(f"episode {self.rec.episode_id}: {len(episode) - 1} steps, return {self.returns[-1]:.2f}, "
                      f"success {bool(episode.success.any())}, policy version {self.weights.version}"
                      + (f", spool {len(self.sender.spool)}" if self.sender is not None else ""))

    def _description(self, seed: int) -> str:
        return self.s.descriptions[seed % len(self.s.descriptions)] if self.s.descriptions else ""


class _SilentLog:
    def info(self, msg: str) -> None:
        pass

    def warning(self, msg: str) -> None:
        pass
