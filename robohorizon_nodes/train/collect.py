"""Collect episodes with a policy: env -> front image -> encoder -> Policy -> action, recorded as an Episode.

    collector = Collector(env, encoder, policy, reward_fn=lambda ep: with_program_rewards(ep, program))
    collector.start(seed=1_000_000, explore=True)
    while (episode := collector.step()) is None:   # one env step per call (the loop interleaves updates)
        ...
    # episode: the same fields as sim.env.rollout_expert's, meta["source"] = "policy", reward from reward_fn;
    # collector.last_front_feat: its (T, N, D) clean front features (the replay need not encode them again)

An episode ends on success (the env terminates; MV-MWM counts an episode a success if any step succeeds), at
the task's step limit (the env truncates) or after ``max_steps`` actions when that is smaller.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from robohorizon_nodes.act.control_step import act, encode_front
from robohorizon_nodes.data.action_space import ACTION_DIM
from robohorizon_nodes.data.episode import Episode, EpisodeBuilder
from robohorizon_nodes.sim.env import RoboHorizonEnv, add_observation


class Collector:
    """Steps one :class:`RoboHorizonEnv` with ``policy`` (CONTRACT.md's Policy: ``reset()``, ``act(feat,
    explore)`` in sim units) on features ``encoder(front (1, H, W, 3) uint8) -> (1, N, D)``; a policy whose
    ``uses_proprio`` is true also gets ``proprio=`` the observation's joint positions and finger gap."""

    def __init__(self, env: RoboHorizonEnv, encoder: Callable[[np.ndarray], np.ndarray], policy,
                 reward_fn: Callable[[Episode], Episode] | None = None, max_steps: int = 0):
        self.env, self.encoder, self.policy = env, encoder, policy
        self.reward_fn = reward_fn
        self.max_steps = int(max_steps)
        self._builder: EpisodeBuilder | None = None
        self._feat: np.ndarray | None = None
        self._feats: list[np.ndarray] = []
        self.last_front_feat: np.ndarray | None = None   # (T, N, D) clean features of the last finished episode
        self._explore = False
        self._done = False

    @property
    def active(self) -> bool:
        return self._builder is not None

    @property
    def step_limit(self) -> int:
        task_limit = self.env.scene.max_steps
        return min(task_limit, self.max_steps) if self.max_steps > 0 else task_limit

    def start(self, seed: int, explore: bool) -> None:
        """Reset the env to ``seed`` and the policy's recurrent state; record the first observation."""
        obs, _ = self.env.reset(seed=int(seed))
        spec = self.env.task.spec
        self._builder = EpisodeBuilder(
            spec.name, int(seed), spec.state_names, description=spec.descriptions[seed % len(spec.descriptions)],
            meta={"source": "policy", "explore": bool(explore), "control_hz": self.env.cfg.control_hz,
                  "max_delta_m": self.env.cfg.max_delta_m})
        add_observation(self._builder, self.env.last_observation, spec.state_names)
        self.policy.reset()
        self._explore = bool(explore)
        self._feat = encode_front(self.encoder, obs["front"])
        self._feats = [self._feat]

    def step(self) -> Episode | None:
        """One control step; the finished Episode (rewards from ``reward_fn``) when this step ended it."""
        if self._builder is None:
            raise RuntimeError("Collector.step() before start()")
        o = self.env.last_observation
        action = act(self.policy, self._feat, self._explore, o.joint_pos, o.gripper_opening_m)
        self._builder.set_last_action(action)
        obs, _, terminated, truncated, _ = self.env.step(action)
        add_observation(self._builder, self.env.last_observation, self.env.task.spec.state_names)
        self._feat = encode_front(self.encoder, obs["front"])   # the last frame too: the replay stores it as copy 0
        self._feats.append(self._feat)
        if terminated or truncated or len(self._builder) - 1 >= self.step_limit:
            episode = self._builder.build(ACTION_DIM)
            self.last_front_feat = np.stack(self._feats)
            self._builder, self._feat, self._feats = None, None, []
            return self.reward_fn(episode) if self.reward_fn is not None else episode
        return None

    def run_episode(self, seed: int, explore: bool) -> Episode:
        """A whole episode from ``seed`` (evaluation, tests)."""
        self.start(seed, explore)
        while (episode := self.step()) is None:
            pass
        return episode

