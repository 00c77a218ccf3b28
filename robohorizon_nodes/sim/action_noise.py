"""Noise on the expert's executed action while its own action is recorded (DART, Laskey et al. 2017).

A policy cloned from clean demos only ever sees the expert's path; once its own small errors take it off that path
it is in states no demo shows, and the errors compound. Perturbing what the expert *executes* puts the demos in
such states, and the recorded action there is the expert's correction back toward its waypoint, since the scripted
expert is closed loop on the commanded target (``Task.expert``).

    noise = ActionNoise(sigma_m=0.01, prob=0.5, seed=episode_seed)
    executed = noise.perturb(action)       # action: the expert's (dx, dy, dz, gripper); it is what gets recorded

Only steps where the expert moves are perturbed: its zero-velocity steps (while the gripper opens or closes, at a
keyframe's pause, while the arm settles) stay still, so the keyframes and the grasp itself are the expert's, and
a perturbed step is followed by an unperturbed one with probability ``1 - prob``, which is when a move reaches its
waypoint exactly (the expert's move loop ends only at zero error).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ActionNoise:
    sigma_m: float          # per-axis Gaussian standard deviation added to dx, dy, dz (metres)
    prob: float = 0.5       # chance that a moving step is perturbed
    seed: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self):
        if not (np.isfinite(self.sigma_m) and self.sigma_m >= 0.0):
            raise ValueError(f"action noise sigma_m must be a finite value >= 0 metres, got {self.sigma_m}")
        if not 0.0 <= self.prob <= 1.0:
            raise ValueError(f"action noise prob must be within [0, 1], got {self.prob}")
        self._rng = np.random.default_rng(self.seed)

    def perturb(self, action: np.ndarray) -> np.ndarray:
        """The action to execute: ``action`` with noise on its xyz where the expert moves; gripper untouched."""
        out = np.array(action, dtype=np.float32, copy=True)
        if self.sigma_m == 0.0 or not np.any(out[:3]):
            return out
        if self._rng.random() < self.prob:
            out[:3] += self._rng.normal(0.0, self.sigma_m, 3).astype(np.float32)
        return out
