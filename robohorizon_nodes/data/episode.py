"""One episode: per-step arrays for the four views, proprioception, actions, task state and rewards.

Shapes (T steps, V views, H = W = resolution):
    images        (T, V, H, W, 3) uint8   views in ``view_names`` order (front, left_shoulder, right_shoulder, wrist)
    joint_pos     (T, J) float32 rad/m    arm joints then finger joints
    joint_vel     (T, J) float32 rad/s
    gripper_open  (T,)   float32          1 = open, 0 = closed (commanded state)
    gripper_opening_m (T,) float32        measured finger gap in metres
    action        (T, A) float32          action taken *after* observing step t (last row is zeros)
    state         (T, S) float32          privileged task state, columns named by ``state_names``
    reward        (T,)   float32          reward observed at step t (0 where no reward program ran)
    stage         (T,)   int16            completed stages at step t (-1 where unknown)
    success       (T,)   bool             sparse task success at step t
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

VIEW_NAMES = ("front", "left_shoulder", "right_shoulder", "wrist")


def check_view_names(views, what: str) -> tuple[str, ...]:
    """``views`` as a tuple of distinct VIEW_NAMES, at least one; ValueError naming ``what`` otherwise."""
    views = (views,) if isinstance(views, str) else tuple(views)
    if not views or len(set(views)) != len(views) or not set(views) <= set(VIEW_NAMES):
        raise ValueError(f"{what}: expected distinct camera names from {list(VIEW_NAMES)}, got {list(views)}")
    return views


def check_online_encoder_views(views, online: bool) -> None:
    """ValueError unless an encoder trained online (agent.mae_online) reads the front camera alone: the learner
    trains and publishes the KMV-MAE's front encoder, and the replay serves front images for it, so no other
    camera's features exist to act on."""
    if online and tuple(views) != ("front",):
        raise ValueError(f"policy_views {list(views)}: an encoder trained online (agent.mae_online) reads the front "
                         f"camera only; keep policy_views [front] or freeze the encoder")


def policy_views(encoder) -> tuple[str, ...]:
    """The cameras a feature encoder reads: its ``views`` (sense/front_encoder.py), the front alone for a bare
    callable."""
    return tuple(getattr(encoder, "views", ("front",)))


# The agent's optional proprioception (agent.proprio): joint positions (7 arm + 2 finger, rad / m) then the measured
# finger gap (m), the observation's "proprio" without its joint velocities.
JOINT_DIM = 9
PROPRIO_DIM = JOINT_DIM + 1


def proprio_vector(joint_pos: np.ndarray, gripper_opening_m: np.ndarray) -> np.ndarray:
    """joint_pos (..., 9), gripper_opening_m (...) -> (..., PROPRIO_DIM) float32; ValueError on another joint count."""
    joint_pos = np.asarray(joint_pos, np.float32)
    if joint_pos.shape[-1:] != (JOINT_DIM,):
        raise ValueError(f"joint_pos: expected {JOINT_DIM} columns (7 arm + 2 finger joints), got {joint_pos.shape}")
    return np.concatenate([joint_pos, np.asarray(gripper_opening_m, np.float32)[..., None]], -1)
REWARD_LABELS_KEY = "reward_labels"  # meta key written by EpisodeStore.write_reward_labels

_ARRAY_FIELDS = {
    "images": (np.uint8, 5),
    "joint_pos": (np.float32, 2),
    "joint_vel": (np.float32, 2),
    "gripper_open": (np.float32, 1),
    "gripper_opening_m": (np.float32, 1),
    "action": (np.float32, 2),
    "state": (np.float32, 2),
    "reward": (np.float32, 1),
    "stage": (np.int16, 1),
    "success": (np.bool_, 1),
}


@dataclasses.dataclass
class Episode:
    task: str
    seed: int
    images: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    gripper_open: np.ndarray
    gripper_opening_m: np.ndarray
    action: np.ndarray
    state: np.ndarray
    reward: np.ndarray
    stage: np.ndarray
    success: np.ndarray
    state_names: tuple[str, ...]
    view_names: tuple[str, ...] = VIEW_NAMES
    description: str = ""
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    def __len__(self) -> int:
        return int(self.images.shape[0])

    @property
    def resolution(self) -> int:
        return int(self.images.shape[2])

    @property
    def succeeded(self) -> bool:
        return bool(self.success[-1]) if len(self) else False

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first field whose dtype, rank or length is wrong."""
        n = None
        for name, (dtype, ndim) in _ARRAY_FIELDS.items():
            arr = getattr(self, name)
            if not isinstance(arr, np.ndarray):
                raise ValueError(f"Episode.{name}: expected a numpy array, got {type(arr).__name__}")
            if arr.dtype != dtype:
                raise ValueError(f"Episode.{name}: expected dtype {np.dtype(dtype)}, got {arr.dtype}")
            if arr.ndim != ndim:
                raise ValueError(f"Episode.{name}: expected {ndim} dims, got shape {arr.shape}")
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise ValueError(f"Episode.{name}: has {arr.shape[0]} steps, images has {n}")
        if self.images.shape[1] != len(self.view_names) or self.images.shape[-1] != 3:
            raise ValueError(
                f"Episode.images: expected (T, {len(self.view_names)}, H, W, 3), got {self.images.shape}"
            )
        if self.state.shape[1] != len(self.state_names):
            raise ValueError(
                f"Episode.state: {self.state.shape[1]} columns but {len(self.state_names)} state_names"
            )

    def state_column(self, name: str) -> np.ndarray:
        try:
            return self.state[:, self.state_names.index(name)]
        except ValueError:
            raise KeyError(f"no task-state value {name!r} in episode; have {list(self.state_names)}") from None

    def state_dict(self, t: int) -> dict[str, float]:
        """The privileged task state at step ``t`` as ``{name: value}``."""
        return {k: float(v) for k, v in zip(self.state_names, self.state[t])}

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in _ARRAY_FIELDS}

    def differences(self, other: "Episode") -> list[str]:
        """Names of the fields in which ``other`` differs: arrays bit for bit (dtype, shape, bytes: NaN payloads
        and -0.0 count), the rest by value and type. ``[]`` means identical."""
        diff = [name for name, arr in self.arrays().items()
                if not (getattr(other, name).dtype == arr.dtype and getattr(other, name).shape == arr.shape
                        and getattr(other, name).tobytes() == arr.tobytes())]
        return diff + [name for name in ("task", "seed", "state_names", "view_names", "description", "meta")
                       if getattr(other, name) != getattr(self, name)
                       or type(getattr(other, name)) is not type(getattr(self, name))]

    @property
    def reward_labels(self) -> dict | None:
        """Where ``reward`` / ``stage`` came from when a reward program labelled them (``meta["reward_labels"]``:
        program sha256, backend, ...), else None (rewards as recorded, stages from the simulator)."""
        return self.meta.get(REWARD_LABELS_KEY)


class EpisodeBuilder:
    """Accumulates steps (e.g. from the simulator or a ROS subscriber) into an :class:`Episode`."""

    def __init__(self, task: str, seed: int, state_names: tuple[str, ...], description: str = "",
                 view_names: tuple[str, ...] = VIEW_NAMES, meta: dict[str, Any] | None = None):
        self.task, self.seed, self.description = task, seed, description
        self.state_names, self.view_names = tuple(state_names), tuple(view_names)
        self.meta = dict(meta or {})
        self._rows: dict[str, list] = {name: [] for name in _ARRAY_FIELDS}

    def __len__(self) -> int:
        return len(self._rows["images"])

    def add(self, *, images, joint_pos, joint_vel, gripper_open, gripper_opening_m, state,
            action=None, reward=0.0, stage=-1, success=False) -> None:
        row = self._rows
        row["images"].append(np.asarray(images, np.uint8))
        row["joint_pos"].append(np.asarray(joint_pos, np.float32))
        row["joint_vel"].append(np.asarray(joint_vel, np.float32))
        row["gripper_open"].append(np.float32(gripper_open))
        row["gripper_opening_m"].append(np.float32(gripper_opening_m))
        row["state"].append(np.asarray(state, np.float32))
        row["action"].append(None if action is None else np.asarray(action, np.float32))
        row["reward"].append(np.float32(reward))
        row["stage"].append(np.int16(stage))
        row["success"].append(bool(success))

    def column(self, name: str) -> np.ndarray:
        """One per-step field of the steps so far, stacked as the built Episode will hold it (not ``action``)."""
        if name == "action" or name not in self._rows:
            raise KeyError(f"no per-step column {name!r} to read before build()")
        if not self._rows[name]:
            raise ValueError("no steps yet")
        return np.stack(self._rows[name])

    def set_last_action(self, action) -> None:
        """Attach the action chosen after the most recent observation."""
        if not self._rows["action"]:
            raise ValueError("no step to attach an action to")
        self._rows["action"][-1] = np.asarray(action, np.float32)

    def build(self, action_dim: int = 4) -> Episode:
        rows = self._rows
        if not rows["images"]:
            raise ValueError("cannot build an empty episode")
        actions = [np.zeros(action_dim, np.float32) if a is None else a for a in rows["action"]]
        arrays = {name: np.stack(vals) for name, vals in rows.items() if name != "action"}
        arrays["action"] = np.stack(actions).astype(np.float32)
        arrays["success"] = arrays["success"].astype(np.bool_)
        return Episode(task=self.task, seed=self.seed, state_names=self.state_names,
                       view_names=self.view_names, description=self.description, meta=self.meta, **arrays)


def episode_summary(episode: Episode) -> dict:
    """Return, success (any step), length and the furthest completed stage of an episode."""
    return {"seed": int(episode.seed), "return": float(np.sum(episode.reward)),
            "success": bool(np.any(episode.success)), "steps": int(len(episode) - 1),
            "max_stage": int(np.max(episode.stage)) if len(episode) else 0}
