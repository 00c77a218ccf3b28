"""An actor's episode in the making, from lock-step messages (decoded by ``data/codec.decode_observation``), with
the reward node's StepRewards attached by step id; and the finished Episode cut into chunks for the replay.

    rec = EpisodeRecorder(episode_id=7, seed=1_000_007, description="...", meta={...})
    rec.add_observation(obs)            # step k (k = 0, 1, ...); ValueError for a step out of order
    rec.set_action(k, action_sim)       # the action taken after observation k (CONTRACT.md units)
    rec.add_reward(k, reward, stage)    # StepReward of observation k, in any order, before or after it arrives
    rec.missing_rewards()               # steps still without one
    rec.states()                        # (T, S) task state so far, as the Episode will hold it (rec.state_names)
    episode = rec.build()
    for i, part in enumerate(chunk_slices(episode, chunk_steps=100)): ...

Rewards arrive by step id from whoever labels the steps — the reward node in the graph (the gated program,
CONTRACT.md: ``reward[t]`` is the program applied to ``state[t]``, ``stage`` from the same message), the
Collector's rewards callable in one process (train/collect.py) — and never from the driver. ``success`` is the
driver's sparse flag.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from robohorizon_nodes.data.episode import Episode, EpisodeBuilder


class EpisodeRecorder:
    def __init__(self, episode_id: int, seed: int, description: str = "", meta: dict | None = None):
        self.episode_id, self.seed, self.description = int(episode_id), int(seed), description
        self.meta = dict(meta or {})
        self._builder: EpisodeBuilder | None = None
        self._state_names: tuple[str, ...] = ()
        self._rewards: dict[int, tuple[float, int]] = {}
        self.done = False
        self.resolution: int | None = None

    def __len__(self) -> int:
        return 0 if self._builder is None else len(self._builder)

    @property
    def next_step(self) -> int:
        return len(self)

    def add_observation(self, obs: dict) -> None:
        """One decoded observation; it must carry step id ``next_step`` and, from step 1, the same views/state."""
        if obs["step_id"] != self.next_step:
            raise ValueError(f"observation step_id {obs['step_id']}, expected {self.next_step}")
        images = obs["images_array"]
        if self._builder is None:
            self._state_names = tuple(obs["state"])
            self.resolution = int(images.shape[1])
            self._builder = EpisodeBuilder(obs["task"], self.seed, self._state_names, self.description,
                                           meta=self.meta)
        elif images.shape[1] != self.resolution or tuple(obs["state"]) != self._state_names:
            raise ValueError(f"observation step {obs['step_id']}: images {images.shape} / state names differ from "
                             f"step 0 ({self.resolution} px)")
        self._builder.add(images=images, joint_pos=obs["joint_pos"], joint_vel=obs["joint_vel"],
                          gripper_open=float(obs["gripper_open"]), gripper_opening_m=obs["gripper_opening_m"],
                          state=[obs["state"][n] for n in self._state_names], success=bool(obs["success"]))
        self.done = bool(obs["done"])

    def set_action(self, step_id: int, action: np.ndarray) -> None:
        if step_id != len(self) - 1:
            raise ValueError(f"action for step {step_id}, but the last observation is step {len(self) - 1}")
        self._builder.set_last_action(action)

    def add_reward(self, step_id: int, reward: float, stage: int) -> None:
        self._rewards[int(step_id)] = (float(reward), int(stage))

    @property
    def state_names(self) -> tuple[str, ...]:
        return self._state_names

    def states(self) -> np.ndarray:
        """(T, S) float32: the task state of every observation so far, as the built Episode's ``state``."""
        if self._builder is None:
            raise ValueError(f"episode {self.episode_id}: no observation yet")
        return self._builder.column("state")

    def missing_rewards(self) -> list[int]:
        return [t for t in range(len(self)) if t not in self._rewards]

    def build(self) -> Episode:
        """The Episode with every step's reward and stage as they arrived (ValueError if one is missing)."""
        missing = self.missing_rewards()
        if missing:
            raise ValueError(f"episode {self.episode_id}: no StepReward for steps {missing[:8]} ({len(missing)})")
        episode = self._builder.build()
        reward = np.array([self._rewards[t][0] for t in range(len(episode))], np.float32)
        stage = np.array([self._rewards[t][1] for t in range(len(episode))], np.int16)
        return dataclasses.replace(episode, reward=reward, stage=stage)


def chunk_slices(episode: Episode, chunk_steps: int) -> list[Episode]:
    """Consecutive slices of at most ``chunk_steps`` steps (the replay reassembles them by chunk index)."""
    if chunk_steps < 1:
        raise ValueError(f"chunk_steps must be >= 1, got {chunk_steps}")
    arrays = episode.arrays()
    return [dataclasses.replace(episode, **{k: v[i:i + chunk_steps] for k, v in arrays.items()})
            for i in range(0, len(episode), chunk_steps)]
