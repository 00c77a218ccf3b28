"""Frame conversions between the actions' world frame and the Franka base frame, and libfranka's pose layout.

libfranka gives and takes poses as 16 floats, a 4x4 homogeneous matrix in COLUMN-major order (``O_T_EE``: the
end effector in the base frame O; translation at indices 12, 13, 14). The actions (msgs/Action.msg) are
world-frame displacements with a yaw about world z; the world frame is the simulator's, the robot base sits at
``base_in_world_m`` rotated by ``base_yaw_in_world_rad`` about z (FrankaConfig).
"""

from __future__ import annotations

import dataclasses

import numpy as np


def pose_from_column_major(values) -> np.ndarray:
    """(16,) column-major (libfranka ``O_T_EE``) -> (4, 4) matrix; ValueError unless a finite rigid transform."""
    flat = np.asarray(values, dtype=np.float64)
    if flat.shape != (16,) or not np.all(np.isfinite(flat)):
        raise ValueError(f"O_T_EE: expected 16 finite floats, got shape {flat.shape}")
    pose = flat.reshape(4, 4, order="F")
    if not np.allclose(pose[3], (0, 0, 0, 1)) or not np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-4):
        raise ValueError(f"O_T_EE: not a rigid transform:\n{pose}")
    return pose


def pose_to_column_major(pose: np.ndarray) -> list[float]:
    """(4, 4) -> the 16 column-major floats ``pylibfranka.CartesianPose`` takes."""
    return [float(v) for v in np.asarray(pose, dtype=np.float64).reshape(-1, order="F")]


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclasses.dataclass(frozen=True)
class BaseFrame:
    """Where the robot base is in the world: position (metres) and yaw about world z (radians)."""

    position_m: tuple[float, float, float]
    yaw_rad: float = 0.0

    def world_to_base_vector(self, v_world) -> np.ndarray:
        """A displacement (3,) from world into base coordinates (rotation only)."""
        return rot_z(-self.yaw_rad) @ np.asarray(v_world, dtype=np.float64)

    def base_to_world_point(self, p_base) -> np.ndarray:
        return rot_z(self.yaw_rad) @ np.asarray(p_base, dtype=np.float64) + np.asarray(self.position_m)

    def world_to_base_point(self, p_world) -> np.ndarray:
        return rot_z(-self.yaw_rad) @ (np.asarray(p_world, dtype=np.float64) - np.asarray(self.position_m))


def displaced_pose(pose_base: np.ndarray, delta_world_m, yaw_delta_rad: float, frame: BaseFrame) -> np.ndarray:
    """The pose (4, 4, base frame) after a world-frame displacement and a yaw about the (world = base) z axis
    through the end effector; the yaw rotates the orientation, not the position."""
    out = np.array(pose_base, dtype=np.float64)
    out[:3, 3] += frame.world_to_base_vector(delta_world_m)
    out[:3, :3] = rot_z(yaw_delta_rad) @ out[:3, :3]   # base z is parallel to world z: the same rotation
    return out
