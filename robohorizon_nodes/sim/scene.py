"""The PyBullet scene: a table, a Franka Panda, four cameras and one task; a lock-step reset/step API.

This is the API the ROS ``sim_node`` (and the gym env) wrap::

    scene = Scene(load_section("sim", preset="cpu"))
    obs = scene.reset("phone_on_base", seed=0)      # or a Task instance
    obs = scene.step(np.array([0.01, 0.0, -0.02, 1.0]), yaw_delta_rad=0.0)

Action: (dx, dy, dz, gripper) - end-effector displacement in metres (world frame; each axis clipped to
``max_delta_m``) and gripper target (>= 0.5 open, < 0.5 closed); optional yaw delta (rad, clipped to
``max_yaw_delta_rad``). One control step = ``substeps`` physics steps at ``physics_hz``.

:class:`Observation` carries ``images`` {view: (H, W, 3) uint8} for VIEW_NAMES (front, left_shoulder,
right_shoulder, wrist), ``joint_names`` / ``joint_pos`` (9,) / ``joint_vel`` (9,) (7 arm joints then 2
fingers), ``gripper_opening_m``, ``gripper_open``, ``task_state`` (privileged, never for the policy),
``stage`` (completed stages so far, monotone over the episode; ``stage_now`` from this step's state only),
``success``, ``done`` (success or step limit), ``step_id`` and ``camera_k``
{view: (3, 3) intrinsics, pixels}.

Determinism: every reset calls ``resetSimulation`` and rebuilds the scene from the seed, so the same seed and
the same actions give bit-identical observations (also across processes).
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import os
import sys

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.action_space import ACTION_DIM
from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.sim.assets import lowpoly_panda_urdf
from robohorizon_nodes.sim.cameras import CameraRig
from robohorizon_nodes.sim.config import SimConfig
from robohorizon_nodes.sim.robot import JOINT_NAMES, PandaRobot
from robohorizon_nodes.sim.shapes import box, create_body
from robohorizon_nodes.sim.task import Task
from robohorizon_nodes.sim.task_spec import completed_stages
from robohorizon_nodes.sim.tasks import make_task

TABLE_HALF_M = (0.75, 0.6, 0.025)
TABLE_CENTRE_XY_M = (-0.1, 0.0)
SETTLE_PHYSICS_STEPS = 60  # let freshly placed objects come to rest before the first observation


@contextlib.contextmanager
def _silenced_c_stdout():
    """PyBullet's C code prints ``argv[0]=`` to stdout on connect; keep it out of CLI output (e.g. JSON)."""
    sys.stdout.flush()
    saved, devnull = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # C stdio buffers must drain into /dev/null, not after the restore
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


@dataclasses.dataclass
class Observation:
    images: dict[str, np.ndarray] | None   # None when rendering was skipped
    joint_names: tuple[str, ...]
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    gripper_opening_m: float
    gripper_open: bool
    task_state: dict[str, float]
    stage: int          # completed stages so far this episode (monotone; a finished stage stays finished)
    stage_now: int      # completed stages judged from this step's task state alone (may drop, e.g. mid-drop)
    success: bool
    done: bool
    step_id: int
    camera_k: dict[str, np.ndarray]

    def image_stack(self) -> np.ndarray:
        """Views stacked as (V, H, W, 3) uint8 in VIEW_NAMES order."""
        if self.images is None:
            raise ValueError("this observation was taken without rendering")
        return np.stack([self.images[v] for v in VIEW_NAMES])

    def proprio(self) -> np.ndarray:
        """(19,) float32: joint positions (9), joint velocities (9), gripper opening (m)."""
        return np.concatenate([self.joint_pos, self.joint_vel, [self.gripper_opening_m]]).astype(np.float32)


def clip_action(action, max_delta_m: float) -> tuple[np.ndarray, bool]:
    """(delta (3,) metres clipped per axis, gripper_open) from a (4,) action; rejects non-finite input."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != (ACTION_DIM,):
        raise ValueError(f"action must have {ACTION_DIM} numbers (dx, dy, dz, gripper), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action has non-finite values: {a}")
    return np.clip(a[:3], -max_delta_m, max_delta_m), bool(a[3] >= 0.5)


class Scene:
    """One PyBullet world (DIRECT mode, no GUI) holding the robot, the cameras and the current task."""

    def __init__(self, cfg: SimConfig | None = None):
        self.cfg = cfg if cfg is not None else load_section("sim", preset="cpu")
        with _silenced_c_stdout():
            self.pb = BulletClient(connection_mode=pybullet.DIRECT)
        self.robot_urdf = lowpoly_panda_urdf(self.cfg.cache_path())
        self.cameras = CameraRig(self.pb, self.cfg)
        self.task: Task | None = None
        self.robot: PandaRobot | None = None
        self.seed: int | None = None
        self.step_id = 0

    @property
    def camera_k(self) -> dict[str, np.ndarray]:
        return self.cameras.camera_k

    @property
    def max_steps(self) -> int:
        if self.task is None:
            raise RuntimeError("reset the scene with a task first")
        return self.cfg.max_steps or self.task.spec.max_steps

    def reset(self, task: Task | str, seed: int, render: bool = True) -> Observation:
        """Rebuild the world for ``task`` (a Task or a registered name) from ``seed``."""
        if isinstance(task, str):
            task = make_task(task)
        pb, cfg = self.pb, self.cfg
        pb.resetSimulation()
        pb.setPhysicsEngineParameter(fixedTimeStep=1.0 / cfg.physics_hz, deterministicOverlappingPairs=1)
        pb.setGravity(0.0, 0.0, -9.81)
        self._build_room()
        self.robot = PandaRobot(pb, self.robot_urdf, cfg)
        self.task, self.seed, self.step_id = task, int(seed), 0
        self.stage_reached = 0
        task.bodies = {}
        task.build(self, np.random.default_rng(int(seed)))
        for _ in range(SETTLE_PHYSICS_STEPS):
            pb.stepSimulation()
        return self.observe(render)

    def _build_room(self) -> None:
        cfg = self.cfg
        top = cfg.table_top_z_m
        centre = (TABLE_CENTRE_XY_M[0], TABLE_CENTRE_XY_M[1], top - TABLE_HALF_M[2])
        self.table = create_body(self.pb, [box(TABLE_HALF_M, rgba=(0.72, 0.58, 0.42, 1.0))], 0.0, centre,
                                 lateral_friction=cfg.object_lateral_friction)
        create_body(self.pb, [box((2.0, 2.0, 0.01), rgba=(0.35, 0.37, 0.40, 1.0))], 0.0, (0.0, 0.0, -0.01))

    def step(self, action, yaw_delta_rad: float = 0.0, render: bool = True) -> Observation:
        """Apply one action (see the module docstring) and return the next observation."""
        if self.task is None or self.robot is None:
            raise RuntimeError("call reset(task, seed) before step()")
        delta, gripper_open = clip_action(action, self.cfg.max_delta_m)
        yaw = float(np.clip(yaw_delta_rad, -self.cfg.max_yaw_delta_rad, self.cfg.max_yaw_delta_rad))
        self.robot.apply_command(delta, gripper_open, yaw)
        for _ in range(self.cfg.substeps):
            self.pb.stepSimulation()
        self.task.after_physics(self)
        self.step_id += 1
        return self.observe(render)

    def observe(self, render: bool = True) -> Observation:
        robot, task = self.robot, self.task
        state = task.task_state(self)
        success = bool(task.success(state))
        stage_now = completed_stages(task.spec, state)
        self.stage_reached = max(self.stage_reached, stage_now)
        joint_pos, joint_vel = robot.joint_state()
        images = None
        if render:
            images = self.cameras.render(*robot.hand_pose())
        return Observation(
            images=images, joint_names=JOINT_NAMES, joint_pos=joint_pos, joint_vel=joint_vel,
            gripper_opening_m=robot.gripper_opening_m(), gripper_open=robot.gripper_open, task_state=state,
            stage=self.stage_reached, stage_now=stage_now, success=success,
            done=success or self.step_id >= self.max_steps, step_id=self.step_id, camera_k=self.camera_k)

    def close(self) -> None:
        try:
            self.pb.disconnect()
        except pybullet.error:
            pass

    def __enter__(self) -> "Scene":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
