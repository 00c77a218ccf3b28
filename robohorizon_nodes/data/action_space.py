"""The 4-d end-effector action in sim units and in policy units, and the one range rule between them (CONTRACT.md).

Sim: dx, dy, dz in metres within +-max_delta_m, gripper 1 = open, 0 = closed.
Policy: a in [-1, 1]^4 = (xyz / max_delta_m, gripper * 2 - 1).
The sim range is the image of :func:`to_sim` and the pre-image of [-1, 1]^4 under :func:`to_policy`;
:func:`sim_range_violation` is the one check of it (the replay refuses stored actions outside it);
:func:`as_replayed` is an agent's own action as the replay would serve it back.

It sits in data/ because every stage speaks it: the simulator and the drivers take sim units, the replay stores
them and serves policy units, and the agents in act/ produce policy units.
"""

from __future__ import annotations

import numpy as np

ACTION_DIM = 4
# Relative slack on |xyz| <= max_delta_m: float32 round-off of an action at exactly the limit (the drivers'
# LockstepGate allows the same).
SIM_RANGE_TOLERANCE = 1e-6


def _check(x: np.ndarray, max_delta_m: float, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    if x.shape[-1:] != (ACTION_DIM,):
        raise ValueError(f"{name} must end in {ACTION_DIM} (dx, dy, dz, gripper), got shape {x.shape}")
    if not max_delta_m > 0:
        raise ValueError(f"max_delta_m must be > 0, got {max_delta_m}")
    return x


def to_policy(action_sim: np.ndarray, max_delta_m: float) -> np.ndarray:
    """(..., 4) sim units -> (..., 4) float32 policy units.

    xyz clipped to [-1, 1]: an action within SIM_RANGE_TOLERANCE beyond the limit still maps into the policy range.
    """
    action_sim = _check(action_sim, max_delta_m, "action_sim")
    out = np.empty_like(action_sim)
    out[..., :3] = np.clip(action_sim[..., :3] / np.float32(max_delta_m), -1.0, 1.0)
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


def as_replayed(a: np.ndarray, max_delta_m: float) -> np.ndarray:
    """(..., 4) policy units, as the actor chose them -> (..., 4) float32 policy units as the replay serves that
    action to the learner: through sim units and back (:func:`to_sim` then :func:`to_policy`), so xyz clipped to
    [-1, 1], NaN -> 0, and the gripper at exactly +-1.

    What an agent feeds back as its previous action: the networks trained on the replay's actions never saw a
    gripper of 0.3, and the driver executed the thresholded one.
    """
    return to_policy(to_sim(a, max_delta_m), max_delta_m)


def sim_range_violation(action_sim: np.ndarray, max_delta_m: float) -> str | None:
    """None if every (..., 4) sim-unit action is in the sim range (|dx|, |dy|, |dz| <= max_delta_m, gripper in
    [0, 1]; NaN is outside), else a reason naming the first step and value outside it."""
    a = _check(action_sim, max_delta_m, "action_sim").reshape(-1, ACTION_DIM)
    limit = max_delta_m * (1 + SIM_RANGE_TOLERANCE)
    inside = np.ones(a.shape, bool)
    inside[:, :3] = np.abs(a[:, :3]) <= limit
    inside[:, 3] = (a[:, 3] >= 0.0) & (a[:, 3] <= 1.0)
    if inside.all():
        return None
    row, col = (int(i[0]) for i in np.nonzero(~inside))
    what = f"{'xyz'[col]} = {a[row, col]:g} m, beyond +-max_delta_m {max_delta_m:g}" if col < 3 \
        else f"gripper = {a[row, col]:g}, outside [0, 1]"
    return f"step {row}: {what} (policy units must lie in [-1, 1])"
