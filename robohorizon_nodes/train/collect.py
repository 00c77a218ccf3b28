"""Collect episodes with a policy in one process: the actor loop actor_node runs (act/actor_cycle.py), driven
synchronously over a RoboHorizonEnv instead of lock-step messages.

    collector = Collector(env, encoder, policy, rewards=step_rewards(program))
    collector.start(seed=1_000_000, explore=True)
    while (episode := collector.step()) is None:   # one env step per call (the loop interleaves updates)
        ...
    # episode: the same fields as sim.env.rollout_expert's, meta["source"] = "policy", reward from ``rewards``;
    # collector.last_front_feat: its (T, N, D) clean front features (the replay need not encode them again)

An episode ends on success (the env terminates; MV-MWM counts an episode a success if any step succeeds), at
the task's step limit (the env truncates) or after ``max_steps`` actions when that is smaller. Its rewards reach
the loop by step id, as reward_node's StepRewards do in the graph: ``rewards(state_names, state (T, S)) -> (T,)``
over the whole episode at its end (one sandbox call), stages from the env (the task spec's completed stages).
"""

from __future__ import annotations

import itertools
from typing import Callable, Sequence

import numpy as np

from robohorizon_nodes.act.actor_cycle import ActorCycle, CycleSettings, ResetReply
from robohorizon_nodes.data.episode import VIEW_NAMES, Episode
from robohorizon_nodes.sim.env import RoboHorizonEnv

Rewards = Callable[[Sequence[str], np.ndarray], np.ndarray]


class Collector:
    """Steps one :class:`RoboHorizonEnv` with ``policy`` (CONTRACT.md's Policy: ``reset()``, ``act(feat,
    explore)`` in sim units) on features ``encoder(front (1, H, W, 3) uint8) -> (1, N, D)`` (or, for an encoder
    with several ``views``, ``encoder.encode_views`` of those cameras: control_step.encode_step); a policy whose
    ``uses_proprio`` is true also gets ``proprio=`` the observation's joint positions and finger gap."""

    def __init__(self, env: RoboHorizonEnv, encoder: Callable[[np.ndarray], np.ndarray], policy,
                 rewards: Rewards | None = None, max_steps: int = 0):
        self.env, self.encoder, self.policy = env, encoder, policy
        self.rewards = rewards
        self.max_steps = int(max_steps)
        self._driver = _EnvDriver(env, self.max_steps)
        self._out = _Shipped()
        spec = env.task.spec
        settings = CycleSettings(
            task=spec.name, resolution=env.cfg.resolution, max_delta_m=env.cfg.max_delta_m, actor_id="collector",
            descriptions=tuple(spec.descriptions), start_on_request=True, keep_features=True,
            extra_meta={"control_hz": env.cfg.control_hz})
        self.cycle = ActorCycle(settings, encoder, policy, self._driver, _FixedWeights(), _Counter(),
                                decode=lambda obs: obs, sender=self._out)
        self.last_front_feat: np.ndarray | None = None   # (T, N, D) clean features of the last finished episode

    @property
    def active(self) -> bool:
        return self.cycle.state != "reset"

    @property
    def step_limit(self) -> int:
        task_limit = self.env.scene.max_steps
        return min(task_limit, self.max_steps) if self.max_steps > 0 else task_limit

    def start(self, seed: int, explore: bool) -> None:
        """Reset the env to ``seed``; the policy's recurrent state is reset when step 0 is acted on."""
        if self.active:
            self.cycle.abandon("a new episode was started")
        self.cycle.request(seed, explore)
        self.cycle.tick()                      # the env resets at once
        if self.cycle.state != "resetting":
            raise RuntimeError(f"the actor loop did not start an episode (state {self.cycle.state!r})")

    def step(self) -> Episode | None:
        """One control step; the finished Episode (rewards from ``rewards``) when this step ended it."""
        if not self.active:
            raise RuntimeError("Collector.step() before start()")
        if self.cycle.state == "resetting":
            self.cycle.tick()                  # step 0 (the reset's observation) acted on, the env stepped
        else:
            self._hand_over()                  # observation k acted on, the env stepped
        if not self._driver.pending["done"]:
            return None                        # observation k + 1 is acted on at the next call
        self._hand_over()                      # the last observation: nothing to act on
        return self._finish()

    def run_episode(self, seed: int, explore: bool) -> Episode:
        """A whole episode from ``seed`` (evaluation, tests)."""
        self.start(seed, explore)
        while (episode := self.step()) is None:
            pass
        return episode

    def _hand_over(self) -> None:
        obs, self._driver.pending = self._driver.pending, None
        self.cycle.on_observation(self._driver.episode_id, obs["step_id"], obs)

    def _finish(self) -> Episode:
        rec, eid = self.cycle.rec, self._driver.episode_id
        reward = (np.zeros(len(rec), np.float32) if self.rewards is None
                  else np.asarray(self.rewards(rec.state_names, rec.states()), np.float32))
        if reward.shape != (len(rec),):
            raise ValueError(f"rewards returned shape {reward.shape} for an episode of {len(rec)} steps")
        for t, (r, stage) in enumerate(zip(reward, self._driver.stages)):
            self.cycle.on_reward(eid, t, float(r), stage)
        self.cycle.tick()                      # every reward is there: the episode is built and shipped
        if self.cycle.state != "reset" or self._out.episode is None:
            raise RuntimeError(f"the actor loop did not finish episode {rec.episode_id}")
        self.last_front_feat = self.cycle.last_front_feat
        episode, self._out.episode = self._out.episode, None
        return episode


class _EnvDriver:
    """The env as the actor loop's driver port: a reset answers at once, an action steps the env at once, and
    the observation it gives waits in ``pending`` until the Collector hands it over, so each ``step()`` call is
    one env step and the policy acts at the same point of the training loop as it did before it."""

    idle = True   # no reset call is ever in flight

    def __init__(self, env: RoboHorizonEnv, max_steps: int):
        self.env, self.max_steps = env, max_steps
        self.episode_id = 0
        self.pending: dict | None = None
        self.stages: list[int] = []            # the env's completed stages of each observation this episode
        self._reply: ResetReply | None = None

    def ready(self) -> bool:
        return True

    def send_reset(self, task: str, seed: int) -> bool:
        self.env.reset(seed=int(seed))
        self.episode_id += 1
        self.stages, self.pending = [], None
        self._reply = ResetReply(True, episode_id=self.episode_id, observation=self._observation(done=False))
        return True

    def poll_reset(self) -> ResetReply | None:
        reply, self._reply = self._reply, None
        return reply

    def reset_failed(self, why: str) -> None:
        raise RuntimeError(why)                # the env's reset never refuses: a refusal is a bug

    def publish_action(self, action: np.ndarray, episode_id: int, step_id: int) -> None:
        _, _, terminated, truncated, _ = self.env.step(action)
        self.pending = self._observation(done=terminated or truncated)

    def _observation(self, done: bool) -> dict:
        """The observation in data/codec.decode_observation's keys (those the actor loop reads)."""
        o, spec = self.env.last_observation, self.env.task.spec
        self.stages.append(int(o.stage))
        return {"images": {v: o.images[v] for v in VIEW_NAMES}, "images_array": o.image_stack(),
                "joint_pos": o.joint_pos, "joint_vel": o.joint_vel, "gripper_opening_m": o.gripper_opening_m,
                "gripper_open": o.gripper_open, "state": {n: o.task_state[n] for n in spec.state_names},
                "step_id": int(o.step_id), "task": spec.name, "success": bool(o.success),
                "done": bool(done or (self.max_steps > 0 and o.step_id >= self.max_steps))}


class _Shipped:
    """The sender port: keeps the finished episode for the Collector to return (nothing spooled)."""
    backpressure = False
    spool = ()

    def __init__(self):
        self.episode: Episode | None = None

    def pump(self) -> None:
        pass

    def ship(self, episode: Episode, episode_id: int) -> None:
        self.episode = episode


class _FixedWeights:
    """The weights port: in one process the policy is the learner's own copy, synced by the training loop."""
    version = newest = 0
    pending = None

    def swap(self) -> None:
        pass


class _Counter:
    def __init__(self):
        self._ids = itertools.count(1)

    def next(self) -> int:
        return next(self._ids)
