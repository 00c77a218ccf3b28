"""One control step, the same wherever a policy drives a robot: the one-process Collector (train/collect.py) and
actor_node (nodes/actor_node.py) both call it, so what the policy sees cannot differ between the two.

    feat = encode_front(encoder, front)                        # (H, W, 3) uint8 -> (N, D) frozen features
    feat = encode_step(encoder, images)     # {view: (H, W, 3)} -> the features of the encoder's views (the same
                                            # as encode_front for a front-only encoder)
    action = act(policy, feat, explore, joint_pos, gripper_opening_m)   # (4,) float32, sim units

``act`` hands the policy its proprioception (9 joint positions and the finger gap) only when the policy reads it
(``policy.uses_proprio``; a policy without the attribute reads none), and refuses an action of the wrong shape
or with a NaN, so a broken policy stops the episode instead of reaching a driver.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from robohorizon_nodes.data.action_space import ACTION_DIM
from robohorizon_nodes.data.episode import policy_views, proprio_vector


def encode_front(encoder: Callable[[np.ndarray], np.ndarray], front: np.ndarray) -> np.ndarray:
    """One front image (H, W, 3) uint8 -> its (N, D) features from ``encoder`` ((B, H, W, 3) -> (B, N, D))."""
    front = np.asarray(front)
    if front.ndim != 3 or front.shape[-1] != 3:
        raise ValueError(f"front image must be (H, W, 3), got {front.shape}")
    return encoder(front[None])[0]


def encode_step(encoder, images: dict[str, np.ndarray]) -> np.ndarray:
    """One step's camera images by name -> the (N x views, D) features of the cameras ``encoder`` reads; ValueError
    naming a camera the observation lacks (or, from the encoder, one of the wrong shape)."""
    views = policy_views(encoder)
    missing = [v for v in views if v not in images]
    if missing:
        raise ValueError(f"the policy reads {list(views)}; the observation has no {missing} image")
    if views == ("front",):
        return encode_front(encoder, images["front"])
    # each image's shape is the encoder's check (encode_views names the camera)
    return encoder.encode_views([np.asarray(images[v])[None] for v in views])[0]


def act(policy, feat: np.ndarray, explore: bool, joint_pos: np.ndarray, gripper_opening_m: float) -> np.ndarray:
    """The policy's action for one step's features; ``joint_pos`` (9,) and ``gripper_opening_m`` are the same
    step's measured joints and finger gap."""
    inputs = {}
    if getattr(policy, "uses_proprio", False):
        inputs["proprio"] = proprio_vector(np.asarray(joint_pos, np.float32), np.float32(gripper_opening_m))
    action = np.asarray(policy.act(feat, explore=bool(explore), **inputs), np.float32)
    if action.shape != (ACTION_DIM,):
        raise ValueError(f"policy.act returned shape {action.shape}, expected ({ACTION_DIM},)")
    if not np.isfinite(action).all():
        raise ValueError(f"policy.act returned a non-finite action {action.tolist()}")
    return action
