"""Motion limits of the Franka driver: workspace bounds, rest-to-rest trajectories at libfranka's 1 kHz, and the
driver's step rate.

One accepted action = one straight-line Cartesian motion (translation + yaw) from the pose reached by the
previous step to the new target, starting and ending at rest (libfranka rejects a motion that finishes while
moving). Its path parameter s(t) in [0, 1] follows a symmetric trapezoid with a third of the time accelerating,
a third cruising and a third braking: peak speed 1.5 d / T and acceleration 4.5 d / T^2 for a distance d in a
time T, so the shortest T within speed v and acceleration a is ``max(1.5 d / v, sqrt(4.5 d / a))``. A step
never takes less than the control period (the rate keeping), and longer when its limits need it.
The joint-space move of Reset uses the same profile on the 7-joint vector.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from robohorizon_nodes.hardware.config import MOTION_TICK_S
from robohorizon_nodes.hardware.frames import rot_z


@dataclasses.dataclass(frozen=True)
class Workspace:
    """Axis-aligned box (base frame, metres) the end-effector target must stay in."""

    low_m: tuple[float, float, float]
    high_m: tuple[float, float, float]

    def violation(self, position_m) -> str | None:
        """None inside the box, else a one-line reason naming each offending axis."""
        p = np.asarray(position_m, dtype=np.float64)
        if not np.all(np.isfinite(p)):
            return f"non-finite target {p.tolist()}"
        out = [f"{axis}={v:.3f} m not in [{lo:.3f}, {hi:.3f}]"
               for axis, v, lo, hi in zip("xyz", p, self.low_m, self.high_m) if not lo <= v <= hi]
        return f"target leaves the workspace (base frame): {', '.join(out)}" if out else None


def min_duration_s(distance: float, max_speed: float, max_acceleration: float) -> float:
    """Shortest time of the 1/3-1/3-1/3 trapezoid over ``distance`` within both limits."""
    distance = abs(float(distance))
    return max(1.5 * distance / max_speed, math.sqrt(4.5 * distance / max_acceleration))


def trapezoid_fraction(t_s: np.ndarray, duration_s: float) -> np.ndarray:
    """s(t) in [0, 1] of the 1/3-1/3-1/3 trapezoid of unit length lasting ``duration_s``."""
    t = np.clip(np.asarray(t_s, dtype=np.float64) / duration_s, 0.0, 1.0)
    a = 4.5                                # unit acceleration in normalised time; peak speed 1.5
    return np.where(t < 1 / 3, 0.5 * a * t**2,
                    np.where(t < 2 / 3, 0.25 + 1.5 * (t - 1 / 3), 1.0 - 0.5 * a * (1.0 - t) ** 2))


def tick_count(duration_s: float) -> int:
    return max(1, math.ceil(duration_s / MOTION_TICK_S - 1e-9))


@dataclasses.dataclass(frozen=True)
class CartesianLimits:
    max_speed_m_s: float
    max_acceleration_m_s2: float
    max_yaw_rate_rad_s: float
    max_yaw_acceleration_rad_s2: float
    min_duration_s: float                  # the control period: a step never takes less

    def duration_s(self, distance_m: float, yaw_rad: float) -> float:
        return max(self.min_duration_s,
                   min_duration_s(distance_m, self.max_speed_m_s, self.max_acceleration_m_s2),
                   min_duration_s(yaw_rad, self.max_yaw_rate_rad_s, self.max_yaw_acceleration_rad_s2))


def cartesian_step(start_pose: np.ndarray, target_pose: np.ndarray, yaw_rad: float,
                   limits: CartesianLimits) -> np.ndarray:
    """(n, 4, 4) poses, one per 1 ms tick, from ``start_pose`` (excluded) to ``target_pose`` (the last one, exactly),
    where ``target_pose``'s orientation is ``start_pose``'s turned by ``yaw_rad`` about z."""
    start_p, target_p = start_pose[:3, 3], target_pose[:3, 3]
    duration = limits.duration_s(float(np.linalg.norm(target_p - start_p)), yaw_rad)
    n = tick_count(duration)
    s = trapezoid_fraction(np.arange(1, n + 1) * MOTION_TICK_S, n * MOTION_TICK_S)
    poses = np.repeat(np.array(start_pose, dtype=np.float64)[None], n, axis=0)
    poses[:, :3, 3] = start_p + s[:, None] * (target_p - start_p)
    for i, si in enumerate(s):
        poses[i, :3, :3] = rot_z(si * yaw_rad) @ start_pose[:3, :3]
    poses[-1] = target_pose
    return poses


def joint_move(start_rad, target_rad, max_speed_rad_s: float, max_acceleration_rad_s2: float) -> np.ndarray:
    """(n, 7) joint positions per 1 ms tick from ``start_rad`` (excluded) to ``target_rad`` (the last one);
    the time is set by the joint that moves furthest."""
    start, target = np.asarray(start_rad, np.float64), np.asarray(target_rad, np.float64)
    distance = float(np.max(np.abs(target - start))) if start.size else 0.0
    n = tick_count(min_duration_s(distance, max_speed_rad_s, max_acceleration_rad_s2))
    s = trapezoid_fraction(np.arange(1, n + 1) * MOTION_TICK_S, n * MOTION_TICK_S)
    path = start + s[:, None] * (target - start)
    path[-1] = target
    return path


@dataclasses.dataclass
class StepDeadline:
    """The rate keeping on the action side: an action must arrive within ``timeout_s`` of the observation it
    answers (monotonic seconds), else it missed its step and is rejected like a stale one."""

    timeout_s: float
    published_at_s: float | None = None

    def start(self, now_s: float) -> None:
        self.published_at_s = now_s

    def missed(self, now_s: float) -> str | None:
        if self.published_at_s is None:
            return None
        late = now_s - self.published_at_s
        if late > self.timeout_s:
            return f"late action: arrived {late:.2f} s after its observation (action_timeout_s={self.timeout_s})"
        return None
