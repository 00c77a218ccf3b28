"""The Task base class: objects from a seed, privileged task state, success, and a scripted expert.

How to add a task (see ``sim/tasks/phone_on_base.py`` for a complete one):

1. Create ``robohorizon_nodes/sim/tasks/<name>.py`` with a subclass of :class:`Task`:

       class MyTask(Task):
           spec = TaskSpec(name="my_task", horizon=2, descriptions=(...), objects=("cube", "tray"),
                           conditions=(...), success_text="...", stages=(Stage(...), Stage(...)),
                           max_steps=200,
                           state_interface=gripper_interface() + object_interface("cube", "the cube")
                           + object_interface("tray", "the tray")
                           + predicate_interface(("grasped.cube", "the cube is held"), ...))

           def build(self, scene, rng):              # create bodies with scene.pb / shapes.create_body
               self.bodies["cube"] = create_body(scene.pb, [box(...)], mass_kg=0.1, pos_m=...)
           def predicates(self, scene, state):        # 0.0/1.0 values named as in state_interface
               return {"grasped.cube": float(self.grasped(scene, "cube"))}
           success_when = ("on.cube.tray",)           # or override success(self, state)
           def expert_waypoints(self, scene):         # grasp-point waypoints (sim/waypoints.py) for the expert
               return pick_and_place(cube_centre, tray_top, carry_z)

2. Register it in ``robohorizon_nodes/sim/tasks/__init__.py`` (``TASKS["my_task"] = MyTask``).

Rules: draw every random number from the ``rng`` passed to :meth:`Task.build` (same seed => same scene;
``sim/placement.py`` has the shared draws); give every stage a ``reach`` pair or a ``joint_target`` (add a
site entity where the goal is no object) so the reward compiler can shape it;
the expert may read privileged state; the policy never does. A task whose physics changes with what happened
(a thread engaging a part pressed into it, ``sim/threads.py``) does it in :meth:`Task.after_physics`. The expert stops (zero velocity) for
``SimConfig.expert_pause_steps`` steps after each gripper change and at waypoints with ``pause=True`` (stage
ends without a gripper change) so that keyframe discovery (ARM/PerAct: joint velocities ~0, gripper unchanged)
finds them.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, Iterator, Mapping, Protocol

import numpy as np

from robohorizon_nodes.sim.frames import fingers_touch_link
from robohorizon_nodes.sim.robot import FINGER_JOINTS
from robohorizon_nodes.sim.shapes import body_pose
from robohorizon_nodes.sim.task_spec import TaskSpec



class TaskScene(Protocol):
    """What a task reads of the scene that holds it (``sim.scene.Scene`` is one): the physics client, the robot
    and the sim config. A protocol, so task.py needs no import of scene.py (which imports the tasks)."""

    pb: Any
    robot: Any
    cfg: Any


def gripper_interface() -> tuple[tuple[str, str, str], ...]:
    return (
        ("gripper.x", "m", "grasp point between the fingertips, world x"),
        ("gripper.y", "m", "grasp point, world y"),
        ("gripper.z", "m", "grasp point, world z (table top is at z = 0.625)"),
        ("gripper.opening_m", "m", "measured gap between the fingers (0 closed, 0.08 fully open)"),
        ("gripper.open", "0/1", "commanded gripper state, 1 = open"),
    )


def object_interface(name: str, meaning: str) -> tuple[tuple[str, str, str], ...]:
    return (
        (f"{name}.x", "m", f"{meaning}: position, world x"),
        (f"{name}.y", "m", f"{meaning}: position, world y"),
        (f"{name}.z", "m", f"{meaning}: position, world z"),
        (f"{name}.yaw_rad", "rad", f"{meaning}: rotation about world z"),
    )


def predicate_interface(*items: tuple[str, str]) -> tuple[tuple[str, str, str], ...]:
    return tuple((name, "0/1", meaning) for name, meaning in items)


def position(state: Mapping[str, float], name: str) -> np.ndarray:
    """Entity ``name``'s position (3,) m from the task state (its ``.x``, ``.y``, ``.z``)."""
    return np.array([state[f"{name}.x"], state[f"{name}.y"], state[f"{name}.z"]])


def xy_in_frame(state: Mapping[str, float], name: str, frame: str) -> tuple[float, float]:
    """Where entity ``name`` is relative to entity ``frame``, along the frame's own x and y (rotated by
    ``<frame>.yaw_rad``): for "is it within this base's / bin's / slot's outline" predicates."""
    dx, dy = state[f"{name}.x"] - state[f"{frame}.x"], state[f"{name}.y"] - state[f"{frame}.y"]
    c, s = np.cos(state[f"{frame}.yaw_rad"]), np.sin(state[f"{frame}.yaw_rad"])
    return c * dx + s * dy, -s * dx + c * dy


@dataclasses.dataclass(frozen=True)
class Waypoint:
    """An expert target for the grasp point (world frame, metres) and the gripper state to set on arrival.

    ``tolerance_m``: if set, wait (zero action) until the measured grasp point is this close before moving on.
    ``pause``: hold still for ``expert_pause_steps`` after arriving (a stage end without a gripper change).
    ``speed_m``: per-step displacement while moving (<= SimConfig.max_delta_m); None = the maximum.
    """

    pos_m: tuple[float, float, float]
    gripper_open: bool = True
    tolerance_m: float | None = None
    pause: bool = False
    speed_m: float | None = None


class Task:
    """Base class of all tasks. Subclasses set ``spec`` and implement build / predicates / success / expert."""

    spec: ClassVar[TaskSpec]
    # Success = every one of these predicates holds (override success() for anything else).
    success_when: ClassVar[tuple[str, ...]] = ()
    # Longest time the expert waits at one waypoint for the arm to arrive (control steps).
    max_settle_steps: ClassVar[int] = 25
    max_move_steps: ClassVar[int] = 120
    settled_joint_speed: ClassVar[float] = 0.02  # rad/s: the arm counts as at rest below this

    def __init__(self) -> None:
        self.bodies: dict[str, int] = {}

    @property
    def name(self) -> str:
        return self.spec.name

    # ---- to implement --------------------------------------------------------------------------------------
    def build(self, scene: TaskScene, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def predicates(self, scene: TaskScene, state: Mapping[str, float]) -> dict[str, float]:
        raise NotImplementedError

    def success(self, state: Mapping[str, float]) -> bool:
        if not self.success_when:
            raise NotImplementedError(f"task {self.name}: set success_when or override success()")
        return all(state[p] > 0.5 for p in self.success_when)

    def expert_waypoints(self, scene: TaskScene) -> list[Waypoint]:
        raise NotImplementedError

    # ---- may override --------------------------------------------------------------------------------------
    def entity_poses(self, scene: TaskScene) -> dict[str, tuple[np.ndarray, float]]:
        """World position (3,) m and yaw (rad) of every entity in ``spec.objects`` (default: its body base)."""
        return {name: body_pose(scene.pb, self.bodies[name]) for name in self.spec.objects}

    def after_physics(self, scene: TaskScene) -> None:
        """Called by ``Scene.step`` after each control step's physics, before the observation: where a task
        changes the physics by what the physics did (a thread engages a part pressed into it). Default: no-op."""

    def joint_values(self, scene: TaskScene) -> dict[str, float]:
        """Articulated joint values named ``<joint>.q`` (for tasks with drawers, lids, doors)."""
        return {}

    # ---- shared --------------------------------------------------------------------------------------------
    def task_state(self, scene: TaskScene) -> dict[str, float]:
        """The privileged task state, keys in ``spec.state_names`` order."""
        robot = scene.robot
        grasp = robot.grasp_position_m()
        state: dict[str, float] = {
            "gripper.x": float(grasp[0]), "gripper.y": float(grasp[1]), "gripper.z": float(grasp[2]),
            "gripper.opening_m": robot.gripper_opening_m(), "gripper.open": float(robot.gripper_open),
        }
        for name, (pos, yaw) in self.entity_poses(scene).items():
            state.update({f"{name}.x": float(pos[0]), f"{name}.y": float(pos[1]), f"{name}.z": float(pos[2]),
                          f"{name}.yaw_rad": float(yaw)})
        state.update(self.joint_values(scene))
        state.update(self.predicates(scene, state))
        names = self.spec.state_names
        if set(state) != set(names):
            raise RuntimeError(f"task {self.name}: task state keys differ from spec.state_interface: "
                               f"extra {sorted(set(state) - set(names))}, missing {sorted(set(names) - set(state))}")
        return {n: state[n] for n in names}

    def grasped(self, scene: TaskScene, name: str, link: int | None = None) -> bool:
        """Both fingers touch the object while the gripper is commanded closed and not fully shut.

        ``link``: only that link of the body counts (a drawer's handle, not anywhere on the cabinet).
        """
        robot = scene.robot
        if robot.gripper_open or robot.gripper_opening_m() < 0.002:
            return False
        if link is None:
            return all(robot.touching(self.bodies[name]))
        return fingers_touch_link(scene.pb, robot.body, FINGER_JOINTS, self.bodies[name], link)

    def expert(self, scene: TaskScene) -> Iterator[np.ndarray]:
        """Scripted demonstration: yields actions (4,) = (dx, dy, dz, gripper) until the plan is done.

        Closed loop on the commanded target, so it is deterministic given the seed. Stops with zero velocity
        at every gripper change and at waypoints with ``pause=True``.
        """
        cfg = scene.cfg
        gripper = 1.0 if scene.robot.gripper_open else 0.0
        zero = np.zeros(3)

        def act(delta: np.ndarray) -> np.ndarray:
            return np.array([*delta, gripper], dtype=np.float32)

        for wp in self.expert_waypoints(scene):
            goal = np.asarray(wp.pos_m, np.float64)
            speed = min(wp.speed_m or cfg.max_delta_m, cfg.max_delta_m)
            for _ in range(self.max_move_steps):
                error = goal - scene.robot.target_m
                if np.max(np.abs(error)) < 1e-6:
                    break
                yield act(np.clip(error, -speed, speed))
            if wp.tolerance_m is not None:
                for _ in range(self.max_settle_steps):
                    near = np.linalg.norm(goal - scene.robot.grasp_position_m()) < wp.tolerance_m
                    # Stop waiting once the arm is at rest: any remaining error is steady state.
                    still = np.max(np.abs(scene.robot.joint_state()[1][:7])) < self.settled_joint_speed
                    if near or still:
                        break
                    yield act(zero)
            want = 1.0 if wp.gripper_open else 0.0
            changed = want != gripper
            if changed:
                gripper = want
                for _ in range(cfg.expert_gripper_steps):
                    yield act(zero)
            if changed or wp.pause:
                for _ in range(cfg.expert_pause_steps):
                    yield act(zero)
        # Come to rest at the end, so the last frame is a stop like every other keyframe.
        for _ in range(self.max_settle_steps):
            if np.max(np.abs(scene.robot.joint_state()[1][:7])) < self.settled_joint_speed:
                break
            yield act(zero)
