"""Two policies that bound what the evaluator may report: the sim's scripted expert (privileged task state, the
demos' source: near 100%) and uniform random actions (near 0%). Both have CONTRACT.md's Policy interface
(``reset()``, ``act(feat, explore)`` in sim units), so :class:`~robohorizon_nodes.train.collect.Collector` and
:func:`~robohorizon_nodes.train.evaluate.evaluate` run them exactly as a trained policy; they ignore the features.

    env = RoboHorizonEnv("phone_on_base", sim_cfg)
    result = evaluate(Collector(env, encoder, ScriptedExpertPolicy(env)), eval_seeds(10_000, 20))
"""

from __future__ import annotations

import numpy as np

from robohorizon_nodes.data.action_space import ACTION_DIM


class ScriptedExpertPolicy:
    """The task's scripted expert (``task.expert(scene)``, as ``rollout_expert`` runs it), restarted at every
    ``reset()`` (the Collector calls it after ``env.reset``); once its plan is done it holds still."""

    def __init__(self, env):
        self.env = env
        self._plan = None
        self._hold = np.array([0.0, 0.0, 0.0, 1.0], np.float32)

    def reset(self) -> None:
        self._plan = self.env.task.expert(self.env.scene)
        self._hold = np.array([0.0, 0.0, 0.0, 1.0], np.float32)

    def act(self, feat, explore: bool) -> np.ndarray:
        if self._plan is None:
            raise RuntimeError("ScriptedExpertPolicy.act() before reset()")
        action = next(self._plan, None)
        if action is None:
            return self._hold
        action = np.asarray(action, np.float32)
        self._hold = np.array([0.0, 0.0, 0.0, action[3]], np.float32)
        return action


class UniformRandomPolicy:
    """Actions drawn uniformly from the env's action box (xyz within +-max_delta_m, gripper open or closed)."""

    def __init__(self, max_delta_m: float, seed: int = 0):
        self.max_delta_m = float(max_delta_m)
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        pass

    def act(self, feat, explore: bool) -> np.ndarray:
        xyz = self.rng.uniform(-self.max_delta_m, self.max_delta_m, 3)
        return np.array([*xyz, float(self.rng.random() < 0.5)], np.float32)[:ACTION_DIM]
