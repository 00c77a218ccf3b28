"""The ``sim`` config section: physics rate, action limits, cameras and caches of the PyBullet simulator.

Loaded from ``config/sim.yaml`` (presets ``cpu`` = 64 px, ``paper`` = 96 px)::

    cfg = load_section("sim", preset="cpu", overrides={"resolution": 128})
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from robohorizon_nodes.config import register_section


@dataclasses.dataclass
class CameraPose:
    """A fixed camera: eye and look-at point in the world frame (metres), vertical field of view (degrees)."""

    eye_m: tuple[float, float, float]
    target_m: tuple[float, float, float]
    fov_deg: float = 60.0


@dataclasses.dataclass
class WristCameraPose:
    """A camera rigidly attached to the hand: offsets along the hand axes (metres, hand frame, +z = the
    approach direction from palm to fingertips)."""

    eye_offset_m: tuple[float, float, float] = (0.07, 0.0, -0.10)
    target_offset_m: tuple[float, float, float] = (-0.01, 0.0, 0.15)
    fov_deg: float = 75.0


@register_section("sim")
@dataclasses.dataclass
class SimConfig:
    resolution: int = 64                  # square RGB views, pixels
    physics_hz: int = 240                 # PyBullet fixed time step = 1 / physics_hz
    substeps: int = 8                     # physics steps per control step: 240 / 8 = 30 Hz control
    max_delta_m: float = 0.02             # per-axis end-effector displacement limit per control step (MV-MWM / ARM-style)
    max_yaw_delta_rad: float = 0.1        # yaw rotation limit per control step
    table_top_z_m: float = 0.625
    robot_base_m: tuple[float, float, float] = (-0.55, 0.0, 0.625)
    # Workspace box that clamps the end-effector target (world frame, metres).
    workspace_low_m: tuple[float, float, float] = (-0.35, -0.45, 0.635)
    workspace_high_m: tuple[float, float, float] = (0.35, 0.45, 1.25)
    # The commanded target may lead the measured grasp point by at most this much, so a blocked arm does
    # not wind up a far-away target.
    max_target_lead_m: float = 0.04
    ik_damping: float = 0.05              # damped least squares on link 11 (FINDINGS: IK succeeds reliably)
    ik_iterations: int = 50
    arm_force_n: tuple[float, ...] = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
    finger_force_n: float = 40.0
    finger_open_m: float = 0.04           # per finger; full opening = 2 x this
    finger_lateral_friction: float = 1.5  # with frictionAnchor: holds objects without slip (FINDINGS)
    object_lateral_friction: float = 1.0
    home_joint_pos: tuple[float, ...] = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785)
    front_camera: CameraPose = dataclasses.field(
        default_factory=lambda: CameraPose((0.55, 0.0, 1.15), (-0.10, 0.0, 0.74), 55.0))
    left_shoulder_camera: CameraPose = dataclasses.field(
        default_factory=lambda: CameraPose((-0.40, 0.55, 1.25), (0.10, -0.05, 0.70), 55.0))
    right_shoulder_camera: CameraPose = dataclasses.field(
        default_factory=lambda: CameraPose((-0.40, -0.55, 1.25), (0.10, 0.05, 0.70), 55.0))
    wrist_camera: WristCameraPose = dataclasses.field(default_factory=WristCameraPose)
    near_m: float = 0.01
    far_m: float = 4.0
    # Generated assets (the low-poly Panda copy) go here; created on first use, never committed.
    cache_dir: str = "~/.cache/robohorizon"
    max_steps: int | None = None          # overrides each task's own step limit when set
    expert_pause_steps: int = 4           # zero-velocity steps the expert holds at each keyframe
    expert_gripper_steps: int = 6         # steps the expert waits for the fingers to open/close

    def validate(self) -> None:
        if self.resolution < 16 or self.resolution > 512:
            raise ValueError(f"resolution must be within 16..512 pixels, got {self.resolution}")
        if self.substeps < 1 or self.physics_hz < 1:
            raise ValueError("substeps and physics_hz must be positive")
        if not 0 < self.max_delta_m <= 0.1:
            raise ValueError(f"max_delta_m must be within (0, 0.1] metres, got {self.max_delta_m}")
        if len(self.arm_force_n) != 7 or len(self.home_joint_pos) != 7:
            raise ValueError("arm_force_n and home_joint_pos need 7 values (one per arm joint)")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError("max_steps must be positive when set")

    @property
    def control_hz(self) -> float:
        return self.physics_hz / self.substeps

    def cache_path(self) -> Path:
        return Path(os.path.expanduser(self.cache_dir))
