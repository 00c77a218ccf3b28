"""Synthetic replay batches in CONTRACT.md's layout, for the plan/act tests."""

from __future__ import annotations

import numpy as np

from robohorizon_nodes.act.config import AgentConfig
from robohorizon_nodes.config import load_section

FEAT_SHAPE = (4, 8)  # N tokens x D for the tiny tests


def tiny_config(**overrides) -> AgentConfig:
    return load_section("agent", preset="tiny", overrides=overrides)


def make_batch(batch: int = 4, steps: int = 8, feat_shape: tuple[int, int] = FEAT_SHAPE, seed: int = 0,
               horizon_len: int = 3, demo: bool = True) -> dict[str, np.ndarray]:
    """A batch whose features, actions and rewards are smooth functions of a per-sequence phase, one episode per
    sequence starting at t = 0, key-horizons of ``horizon_len`` steps."""
    rng = np.random.default_rng(seed)
    n, d = feat_shape
    t = np.arange(steps, dtype=np.float32)
    phase = rng.uniform(0, 2 * np.pi, size=(batch, 1)).astype(np.float32)
    basis = rng.normal(size=(n, d)).astype(np.float32)
    wave = np.sin(0.5 * t[None, :] + phase)  # (B, T)
    feat = wave[:, :, None, None] * basis[None, None] + 0.1 * rng.normal(size=(batch, steps, n, d)).astype(np.float32)
    action = np.stack([np.cos(0.5 * t[None, :] + phase + k) for k in range(4)], -1).astype(np.float32) * 0.8
    action[:, :, 3] = np.sign(action[:, :, 3])
    action[:, 0] = 0.0  # the action that led to an episode's first step: none
    is_first = np.zeros((batch, steps), bool)
    is_first[:, 0] = True
    steps_left = (horizon_len - (np.arange(steps) % horizon_len)).astype(np.int32)
    return {
        "feat": feat.astype(np.float32),
        "action": action,
        "reward": (1.0 + wave).astype(np.float32),
        "is_first": is_first,
        "is_demo": np.full((batch, steps), demo),
        "success": np.zeros((batch, steps), bool),
        "horizon_id": (np.arange(steps) // horizon_len)[None].repeat(batch, 0).astype(np.int32),
        "steps_to_horizon_end": steps_left[None].repeat(batch, 0),
    }
