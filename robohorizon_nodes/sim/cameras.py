"""Four RGB cameras like RLBench's: front, left_shoulder, right_shoulder (fixed) and wrist (moves with the hand).

Rendering uses PyBullet's CPU TinyRenderer, shadows off. Images are square (H = W = ``resolution``), uint8 RGB.
Intrinsics follow the pinhole model of the OpenGL projection PyBullet uses:
    fy = fx = (H / 2) / tan(fov_y / 2),  cx = W / 2, cy = H / 2   (pixels)
"""

from __future__ import annotations

import numpy as np

from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.sim.config import CameraPose, SimConfig


# One explicit light direction (world frame, towards the light) shared by all views, so shading is the same
# scene lighting from every viewpoint.
LIGHT_DIRECTION = (0.4, -0.3, 1.0)


def intrinsics_from_fov(fov_deg: float, resolution: int) -> np.ndarray:
    """3x3 camera matrix K (pixels) of a square pinhole camera with vertical field of view ``fov_deg``."""
    f = 0.5 * resolution / np.tan(np.deg2rad(fov_deg) / 2.0)
    c = resolution / 2.0
    return np.array([[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]])


class CameraRig:
    """Renders the four views of one scene; the wrist view needs the hand pose at render time."""

    def __init__(self, pb, cfg: SimConfig):
        self.pb, self.cfg = pb, cfg
        self.resolution = cfg.resolution
        fixed: dict[str, CameraPose] = {"front": cfg.front_camera, "left_shoulder": cfg.left_shoulder_camera,
                                        "right_shoulder": cfg.right_shoulder_camera}
        self._fixed_views = {name: pb.computeViewMatrix(list(pose.eye_m), list(pose.target_m), [0.0, 0.0, 1.0])
                             for name, pose in fixed.items()}
        fovs = {name: pose.fov_deg for name, pose in fixed.items()}
        fovs["wrist"] = cfg.wrist_camera.fov_deg
        self._projections = {name: pb.computeProjectionMatrixFOV(fovs[name], 1.0, cfg.near_m, cfg.far_m)
                             for name in VIEW_NAMES}
        self.camera_k = {name: intrinsics_from_fov(fovs[name], self.resolution) for name in VIEW_NAMES}

    def wrist_view_matrix(self, hand_pos_m: np.ndarray, hand_rot: np.ndarray):
        w = self.cfg.wrist_camera
        eye = hand_pos_m + hand_rot @ np.asarray(w.eye_offset_m)
        target = hand_pos_m + hand_rot @ np.asarray(w.target_offset_m)
        up = hand_rot[:, 0]  # hand x axis: keeps the image upright relative to the gripper
        return self.pb.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())

    def _view_matrix(self, name: str, hand_pos_m: np.ndarray, hand_rot: np.ndarray):
        return self._fixed_views[name] if name in self._fixed_views else self.wrist_view_matrix(hand_pos_m, hand_rot)

    def render(self, hand_pos_m: np.ndarray, hand_rot: np.ndarray) -> dict[str, np.ndarray]:
        """All four views as ``{view: (H, W, 3) uint8}`` in ``VIEW_NAMES`` order."""
        images = {}
        for name in VIEW_NAMES:
            _, _, rgba, _, _ = self.pb.getCameraImage(
                self.resolution, self.resolution, viewMatrix=self._view_matrix(name, hand_pos_m, hand_rot),
                projectionMatrix=self._projections[name],
                renderer=self.pb.ER_TINY_RENDERER, shadow=0, lightDirection=list(LIGHT_DIRECTION),
                flags=self.pb.ER_NO_SEGMENTATION_MASK)
            rgb = np.asarray(rgba, dtype=np.uint8).reshape(self.resolution, self.resolution, 4)[..., :3]
            images[name] = np.ascontiguousarray(rgb)
        return images

    def body_ids(self, name: str, hand_pos_m: np.ndarray, hand_rot: np.ndarray,
                 resolution: int | None = None) -> np.ndarray:
        """Which body each pixel of view ``name`` shows, ``(H, W)`` int (-1: none), at ``resolution`` (default the
        rig's) with the same view and projection as ``render``: for measuring what a view resolves, never an input
        of a policy."""
        res = resolution or self.resolution
        _, _, _, _, seg = self.pb.getCameraImage(res, res, viewMatrix=self._view_matrix(name, hand_pos_m, hand_rot),
                                                 projectionMatrix=self._projections[name],
                                                 renderer=self.pb.ER_TINY_RENDERER, shadow=0)
        return np.asarray(seg, dtype=np.int64).reshape(res, res)
