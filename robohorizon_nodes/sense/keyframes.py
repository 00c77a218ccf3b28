"""Keyframe discovery and key-horizon segmentation (paper §3.3, "Keyframe Discovery").

The heuristic is the one of ARM / C2F-ARM / PerAct (the paper cites James et al. 2022). Frame ``t`` (``t > 0``)
is a keyframe when any of these holds:

1. **gripper change**: ``gripper_open[t] != gripper_open[t - 1]`` (the expert just grasped or released);
2. **last frame**: ``t == T - 1`` (the demo ended; the task is done);
3. **stop**: every joint velocity is within ``vel_threshold`` (0.1) of zero, the gripper state is the same at
   ``t - 2, t - 1, t, t + 1`` (we are not in the middle of a grasp), ``t`` is not the second-to-last frame
   (that would only duplicate the last-frame keyframe), and no stop fired in the ``stop_buffer`` (4) steps
   before (an arm decelerating over several frames yields one keyframe, not a run of them).

As in the reference heuristic, if the last two keyframes are adjacent frames the earlier one is dropped (the
end of the demo is one event). Frame 0 is never a keyframe.

Key-horizon ``i`` spans frames ``keyframes[i] .. keyframes[i + 1]`` *inclusive*, so adjacent key-horizons share
their boundary keyframe and the number of frames varies with the time between keyframes. **The first key-horizon
runs from frame 0 to the first keyframe** (frame 0 acts as an anchor without being a keyframe): the paper's
``m - 1`` horizons between ``m`` keyframes would otherwise never train on the approach to the first grasp.
``include_initial_horizon=False`` gives the paper's literal ``m - 1`` horizons.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class KeyHorizon:
    """Frames ``start .. end`` inclusive of one episode."""

    start: int
    end: int

    def __len__(self) -> int:
        return self.end - self.start + 1

    def frames(self) -> np.ndarray:
        return np.arange(self.start, self.end + 1)


def discover_keyframes(joint_vel: np.ndarray, gripper_open: np.ndarray, vel_threshold: float = 0.1,
                       stop_buffer: int = 4, velocity_columns: int = 0) -> list[int]:
    """Keyframe indices (ascending) of one trajectory by the rules in the module docstring.

    joint_vel (T, J) rad/s; gripper_open (T,) 1 = open, 0 = closed. ``velocity_columns`` > 0 uses only the first
    that many joints for the stop test (e.g. the 7 arm joints without the fingers); 0 uses all columns.
    """
    joint_vel = np.asarray(joint_vel, np.float64)
    gripper = np.asarray(gripper_open) > 0.5  # commanded state is 0/1; threshold so float noise cannot fake a change
    if joint_vel.ndim != 2 or gripper.ndim != 1 or joint_vel.shape[0] != gripper.shape[0]:
        raise ValueError(f"expected joint_vel (T, J) and gripper_open (T,), got {joint_vel.shape} and {gripper.shape}")
    if velocity_columns > 0:
        joint_vel = joint_vel[:, :velocity_columns]
    n = len(gripper)
    keyframes: list[int] = []
    buffer = 0
    for t in range(n):
        small_velocity = bool(np.all(np.abs(joint_vel[t]) <= vel_threshold))
        gripper_steady = 2 <= t < n - 2 and gripper[t - 2] == gripper[t - 1] == gripper[t] == gripper[t + 1]
        stopped = buffer <= 0 and small_velocity and gripper_steady
        buffer = stop_buffer if stopped else buffer - 1
        changed = t > 0 and gripper[t] != gripper[t - 1]
        if t > 0 and (changed or t == n - 1 or stopped):
            keyframes.append(t)
    if len(keyframes) > 1 and keyframes[-1] - 1 == keyframes[-2]:
        keyframes.pop(-2)
    return keyframes


def check_trajectory(joint_vel: np.ndarray, gripper_open: np.ndarray) -> None:
    """Raise ValueError naming the first bad frame: a non-finite joint velocity (a NaN compares as "not small"
    and would silently hide every stop) or a gripper value other than 0/1 (the state is a binary command)."""
    joint_vel, gripper_open = np.asarray(joint_vel), np.asarray(gripper_open)  # (T, J), (T,)
    bad = ~np.isfinite(joint_vel)
    if bad.any():
        t, j = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"joint_vel holds {int(bad.sum())} non-finite value(s); first at frame {t}, "
                         f"joint {j}: {joint_vel[t, j]}")
    off = (gripper_open != 0) & (gripper_open != 1)
    if off.any():
        t = int(np.flatnonzero(off)[0])
        raise ValueError(f"gripper_open must be 0 (closed) or 1 (open); {int(off.sum())} frame(s) are not, "
                         f"first frame {t}: {gripper_open[t]}")


class KeyHorizonSegmenter:
    """Splits an episode (or its raw arrays) into keyframes and key-horizons.

    >>> seg = KeyHorizonSegmenter()
    >>> keyframes, horizons = seg.segment(episode.joint_vel, episode.gripper_open)
    """

    def __init__(self, vel_threshold: float = 0.1, stop_buffer: int = 4, velocity_columns: int = 0,
                 include_initial_horizon: bool = True):
        self.vel_threshold = vel_threshold
        self.stop_buffer = stop_buffer
        self.velocity_columns = velocity_columns
        self.include_initial_horizon = include_initial_horizon

    @classmethod
    def from_config(cls, cfg) -> "KeyHorizonSegmenter":
        """From a :class:`robohorizon_nodes.sense.config.SenseConfig`."""
        return cls(cfg.keyframe_vel_threshold, cfg.keyframe_stop_buffer, cfg.keyframe_velocity_columns,
                   cfg.include_initial_horizon)

    def keyframes(self, joint_vel: np.ndarray, gripper_open: np.ndarray) -> list[int]:
        return discover_keyframes(joint_vel, gripper_open, self.vel_threshold, self.stop_buffer,
                                  self.velocity_columns)

    def horizons(self, keyframes: list[int]) -> list[KeyHorizon]:
        anchors = ([0] if self.include_initial_horizon else []) + list(keyframes)
        return [KeyHorizon(a, b) for a, b in zip(anchors[:-1], anchors[1:]) if b > a]

    def segment(self, joint_vel: np.ndarray, gripper_open: np.ndarray) -> tuple[list[int], list[KeyHorizon]]:
        keyframes = self.keyframes(joint_vel, gripper_open)
        return keyframes, self.horizons(keyframes)

    def segment_episode(self, episode) -> tuple[list[int], list[KeyHorizon]]:
        return self.segment(episode.joint_vel, episode.gripper_open)
