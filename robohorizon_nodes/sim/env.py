"""A ``gymnasium.Env`` over the scene, and the expert rollout that turns a scripted demo into an Episode.

    env = RoboHorizonEnv("phone_on_base", load_section("sim", preset="cpu"))
    obs, info = env.reset(seed=0)       # obs: {"front", "left_shoulder", "right_shoulder", "wrist": (H, W, 3)
                                        #       uint8, "proprio": (19,) float32}
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    # info: {"task_state": {name: float}, "stage": int, "success": bool}

The reward is the sparse success signal (1.0 on success); the dense staged rewards come from the Recognize
stage's reward programs applied to ``info["task_state"]``. ``terminated`` = success, ``truncated`` = step
limit. ``episode = rollout_expert(scene, "phone_on_base", seed=3)`` records one demonstration.

Every registered task is also a gymnasium id: ``gymnasium.make("RoboHorizon/phone_on_base-v0")`` (after
importing this module; ``config=`` may be passed to ``make``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.action_space import ACTION_DIM
from robohorizon_nodes.data.episode import VIEW_NAMES, Episode, EpisodeBuilder
from robohorizon_nodes.sim.action_noise import ActionNoise
from robohorizon_nodes.sim.config import SimConfig
from robohorizon_nodes.sim.scene import Observation, Scene
from robohorizon_nodes.sim.task import Task
from robohorizon_nodes.sim.tasks import TASKS, make_task

PROPRIO_DIM = 19


class RoboHorizonEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, task: Task | str, config: SimConfig | None = None, render_mode: str | None = None):
        self.cfg = config if config is not None else load_section("sim", preset="cpu")
        self.task = make_task(task) if isinstance(task, str) else task
        self.scene = Scene(self.cfg)
        self.render_mode = render_mode
        r, m = self.cfg.resolution, self.cfg.max_delta_m
        spaces = {v: gym.spaces.Box(0, 255, (r, r, 3), np.uint8) for v in VIEW_NAMES}
        spaces["proprio"] = gym.spaces.Box(-np.inf, np.inf, (PROPRIO_DIM,), np.float32)
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = gym.spaces.Box(np.array([-m, -m, -m, 0.0], np.float32),
                                           np.array([m, m, m, 1.0], np.float32), (ACTION_DIM,), np.float32)
        self._last: Observation | None = None

    def _obs(self, o: Observation) -> dict[str, np.ndarray]:
        out = {v: o.images[v] for v in VIEW_NAMES}
        out["proprio"] = o.proprio()
        return out

    @staticmethod
    def _info(o: Observation) -> dict[str, Any]:
        return {"task_state": dict(o.task_state), "stage": o.stage, "success": o.success}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # With no seed, draw the scene seed from the env's generator (seeded by gymnasium).
        scene_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        self._last = self.scene.reset(self.task, scene_seed)
        return self._obs(self._last), self._info(self._last)

    def step(self, action):
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        o = self.scene.step(action)
        self._last = o
        terminated = o.success
        truncated = (not terminated) and o.step_id >= self.scene.max_steps
        return self._obs(o), float(o.success), terminated, truncated, self._info(o)

    @property
    def last_observation(self) -> Observation | None:
        """The scene's latest :class:`Observation` (proprioception, task state, stage, success, images), for code
        that records the same Episode fields as :func:`rollout_expert`."""
        return self._last

    def render(self):
        if self._last is None or self._last.images is None:
            return None
        return np.concatenate([self._last.images[v] for v in VIEW_NAMES], axis=1)

    def close(self):
        self.scene.close()


def add_observation(builder: EpisodeBuilder, o: Observation, spec_names: tuple[str, ...]) -> None:
    """Append observation ``o`` to ``builder`` as one Episode step (state columns in ``spec_names`` order)."""
    builder.add(images=o.image_stack(), joint_pos=o.joint_pos, joint_vel=o.joint_vel,
                gripper_open=float(o.gripper_open), gripper_opening_m=o.gripper_opening_m,
                state=[o.task_state[n] for n in spec_names], stage=o.stage, success=o.success)


def rollout_expert(scene: Scene, task: Task | str, seed: int, description: str | None = None,
                   noise: ActionNoise | None = None) -> Episode:
    """Run the scripted expert for ``task`` from ``seed`` and record every step as an :class:`Episode`.

    The episode holds T = (actions + 1) observations; ``action[t]`` is the action taken after observation t
    (the last row is zeros). ``stage`` is the number of completed stages from the task spec. The rollout
    ends when the expert's plan is done or at the step limit; check ``episode.succeeded``. With ``noise`` the
    executed action is ``noise.perturb(action)`` while ``action[t]`` stays the expert's own (see
    :mod:`~robohorizon_nodes.sim.action_noise`); the meta says so.
    """
    o = scene.reset(task, seed)
    task = scene.task
    spec = task.spec
    if description is None:
        description = spec.descriptions[seed % len(spec.descriptions)]
    builder = EpisodeBuilder(spec.name, seed, spec.state_names, description=description,
                             meta={"source": "scripted_expert", "control_hz": scene.cfg.control_hz,
                                   "max_delta_m": scene.cfg.max_delta_m,
                                   **({} if noise is None else {"action_noise": {"sigma_m": noise.sigma_m,
                                                                                 "prob": noise.prob}})})
    add_observation(builder, o, spec.state_names)
    for action in task.expert(scene):
        if scene.step_id >= scene.max_steps:
            break
        builder.set_last_action(action)
        o = scene.step(action if noise is None else noise.perturb(action))
        add_observation(builder, o, spec.state_names)
    return builder.build(ACTION_DIM)


def run_expert_headless(scene: Scene, task: Task | str, seed: int) -> tuple[bool, int]:
    """The expert without rendering (for success-rate benchmarks): (success at the end, control steps)."""
    o = scene.reset(task, seed, render=False)
    for action in scene.task.expert(scene):
        if scene.step_id >= scene.max_steps:
            break
        o = scene.step(action, render=False)
    return bool(o.success), int(o.step_id)


def gym_id(task_name: str) -> str:
    return f"RoboHorizon/{task_name}-v0"


def register_gym_ids() -> None:
    """Register ``RoboHorizon/<task>-v0`` for every task in the registry (idempotent)."""
    for name in TASKS:
        if gym_id(name) not in gym.registry:
            gym.register(id=gym_id(name), entry_point=RoboHorizonEnv, kwargs={"task": name})


register_gym_ids()
