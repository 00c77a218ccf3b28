"""Sim units <-> policy units for the 4-d end-effector action (CONTRACT.md).

Sim: dx, dy, dz in metres within +-max_delta_m, gripper 1 = open, 0 = closed.
Policy: a in [-1, 1]^4 = (xyz / max_delta_m, gripper * 2 - 1).
"""

from __future__ import annotations

import numpy as np

ACTION_DIM = 4


def _check(x: np.ndarray, max_delta_m: float, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    if x.shape[-1:] != (ACTION_DIM,):
        raise ValueError(f"{name} must end in {ACTION_DIM} (dx, dy, dz, gripper), got shape {x.shape}")
    if not max_delta_m > 0:
        raise ValueError(f"max_delta_m must be > 0, got {max_delta_m}")
    return x


def to_policy(action_sim: np.ndarray, max_delta_m: float) -> np.ndarray:
    """(..., 4) sim units -> (..., 4) float32 policy units."""
    action_sim = _check(action_sim, max_delta_m, "action_sim")
    out = np.empty_like(action_sim)
    out[..., :3] = action_sim[..., :3] / np.float32(max_delta_m)
    out[..., 3] = action_sim[..., 3] * 2.0 - 1.0
    return out


def to_sim(a: np.ndarray, max_delta_m: float) -> np.ndarray:
    """(..., 4) policy units -> (..., 4) float32 sim units the driver always accepts.

    xyz clipped to +-max_delta_m (NaN -> 0), gripper 1.0 if a[3] > 0 else 0.0 (NaN -> closed).
    """
    a = _check(a, max_delta_m, "a")
    out = np.empty_like(a)
    xyz = np.nan_to_num(a[..., :3], nan=0.0, posinf=1.0, neginf=-1.0)
    out[..., :3] = np.clip(xyz, -1.0, 1.0) * np.float32(max_delta_m)
    out[..., :3] = np.clip(out[..., :3], -max_delta_m, max_delta_m)  # float rounding of the product
    out[..., 3] = (a[..., 3] > 0).astype(np.float32)
    return out
