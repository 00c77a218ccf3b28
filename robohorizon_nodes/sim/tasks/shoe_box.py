"""The shoe box and the two shoes that ``take_shoes_out_of_box`` and ``put_shoes_in_box`` share.

The box (``sim/articulated.py``: :func:`~robohorizon_nodes.sim.articulated.shoe_box_urdf`) has a lid hinged
along its back edge (joint ``lid``, q in rad, 0 = closed, pi/2 = upright) and a drop handle pinned to the
lid's front edge, which the top-down gripper closes on; the expert carries it along the arc about the hinge
to ~100 deg, where the lid rests open. The box is placed with its hinge on the robot's side (yaw ~pi), so the
robot reaches over the box for the handle and swings the lid towards itself, and the open box faces the front
camera. A shoe is three boxes (sole, upper, heel counter), its length along the box's x axis so that the
fingers (closing along world y) span its width.

:class:`ShoeBoxTask` holds the box, the shoes, the lid's state, the shoe predicates, the spec parts both
tasks state the same way (:func:`shoe_interface`, :func:`shoe_predicates_interface`,
:func:`shoe_task_stages`, ``SHOE_TASK_CONDITIONS``) and the lid-opening and pick-and-place motions.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from robohorizon_nodes.sim import articulated as art
from robohorizon_nodes.sim import frames
from robohorizon_nodes.sim.shapes import box, create_body
from robohorizon_nodes.sim.task import Task, Waypoint, object_interface, position, predicate_interface
from robohorizon_nodes.sim.task_spec import Stage
from robohorizon_nodes.sim.waypoints import pick, pick_and_place

BOX = art.ShoeBoxGeometry()
SHOE_LENGTH_M = 0.10          # along the box's x axis, so the fingers (closing along world y) span its width
SHOE_WIDTH_M = 0.04
SOLE_HALF_Z_M = 0.0075
UPPER_HALF_Z_M = 0.0125
SHOE_MASS_KG = 0.08
SHOE_GRASP_ABOVE_SOLE_M = 0.028   # high enough that the 21 cm wide hand stays above the box walls
SHOE_SLOT_Y_M = 0.065             # shoe1 at +y, shoe2 at -y inside the box
OPEN_Q_RAD = 1.40                 # the box counts as open from 80 deg
LID_OPENED_Q_RAD = 1.75           # where the expert leaves the lid (past upright, so it stays open)
LID_FRICTION_NM = 0.3
HANDLE_FRICTION_NM = 0.02
SIDE_SPOT_Y_M = 0.27             # box frame: beside the box, where shoes lie on the table (clear of the hand)
SHOE_COLOURS = {"shoe1": (0.15, 0.25, 0.60, 1.0), "shoe2": (0.60, 0.15, 0.20, 1.0)}


def shoe_interface() -> tuple[tuple[str, str, str], ...]:
    return (object_interface("box", "the shoe box's floor centre")
            + object_interface("lid_handle", "the point of the lid's handle where the fingers close")
            + object_interface("shoe1", "centre of shoe1's sole") + object_interface("shoe2", "centre of shoe2's sole")
            + (("lid.q", "rad", "lid angle about the back hinge (0 closed, 1.57 upright)"),))


def shoe_predicates_interface() -> tuple[tuple[str, str, str], ...]:
    """Both shoe tasks report every shoe predicate (in / on the table), whichever their stages use."""
    return predicate_interface(
        ("open.box", f"lid.q >= {OPEN_Q_RAD} rad"),
        ("grasped.shoe1", "shoe1 is held by both fingers"), ("grasped.shoe2", "shoe2 is held by both fingers"),
        ("in.shoe1.box", "shoe1 lies inside the box, released"),
        ("in.shoe2.box", "shoe2 lies inside the box, released"),
        ("on.shoe1.table", "shoe1 rests on the table outside the box, released"),
        ("on.shoe2.table", "shoe2 rests on the table outside the box, released"))


# The first conditions of both shoe tasks; each task adds where a shoe counts as placed and what success is.
SHOE_TASK_CONDITIONS = (
    "Graspable objects are shoe1 and shoe2.",
    f"The box is considered successfully opened when lid.q is at least {OPEN_Q_RAD} rad (80 degrees).",
    "A shoe is considered grasped when both fingers touch it while the gripper is closed.",
)


def shoe_task_stages(place_text: str, place_predicate: str, place_target: str) -> tuple[Stage, ...]:
    """open the box -> grasp shoe1 -> place shoe1 -> grasp shoe2 -> place shoe2. The place stages read
    ``place_text`` / ``place_predicate`` / ``place_target`` with ``{shoe}`` standing for shoe1 or shoe2."""
    stages = [Stage("open_box", "open the box lid", done_when=("open.box",), reach=("gripper", "lid_handle"),
                    joint_target=("lid.q", 1.57))]
    for shoe in ("shoe1", "shoe2"):
        stages += [Stage(f"grasp_{shoe}", f"grasp {shoe}", done_when=(f"grasped.{shoe}",),
                         reach=("gripper", shoe)),
                   Stage(f"place_{shoe}", place_text.format(shoe=shoe),
                         done_when=(place_predicate.format(shoe=shoe),), reach=(shoe, place_target.format(shoe=shoe)))]
    return tuple(stages)


class ShoeBoxTask(Task):
    """Shared by the two shoe tasks: a shoe box with a hinged lid and two shoes."""

    def _build_box(self, scene, rng: np.random.Generator) -> None:
        top = scene.cfg.table_top_z_m
        xy = (rng.uniform(-0.01, 0.04), rng.uniform(-0.05, 0.05))
        # Hinge on the robot's side (yaw ~pi): the opened lid then stands between robot and box, not between
        # box and front camera, so the front view (the policy's only view in the paper) sees into the box.
        self.bodies["box"] = art.load_urdf_text(scene.pb, art.shoe_box_urdf(BOX), (*xy, top),
                                                np.pi + rng.uniform(-0.1, 0.1), fixed=True)
        frames.apply_joint_friction(scene.pb, self.bodies["box"], LID_FRICTION_NM)
        self.lid_joint = frames.joint_index(scene.pb, self.bodies["box"], "lid")
        handle_joint = frames.joint_index(scene.pb, self.bodies["box"], "lid_handle")
        # Just enough friction that the handle stays level at rest; the grasp turns it freely.
        frames.set_joint_friction(scene.pb, self.bodies["box"], handle_joint, HANDLE_FRICTION_NM)

    def _make_shoe(self, scene, name: str, pos_m, yaw_rad: float) -> None:
        colour = SHOE_COLOURS[name]
        half_l, half_w = SHOE_LENGTH_M / 2, SHOE_WIDTH_M / 2
        parts = [box((half_l, half_w, SOLE_HALF_Z_M), rgba=(0.92, 0.92, 0.92, 1.0)),
                 box((half_l, half_w - 0.001, UPPER_HALF_Z_M), pos_m=(0, 0, SOLE_HALF_Z_M + UPPER_HALF_Z_M),
                     rgba=colour),
                 # heel counter at the back (+x), so the toe points towards the robot
                 box((0.015, half_w - 0.003, 0.005), pos_m=(half_l - 0.015, 0, SOLE_HALF_Z_M + 2 * UPPER_HALF_Z_M
                                                            + 0.005), rgba=colour)]
        self.bodies[name] = create_body(scene.pb, parts, SHOE_MASS_KG, pos_m, yaw_rad=yaw_rad,
                                        lateral_friction=scene.cfg.object_lateral_friction)

    @staticmethod
    def _side_spots_local() -> dict[str, tuple[float, float, float]]:
        """Table places beside the box (box frame, on the table top), shoe1 on its slot's side."""
        return {"shoe1": (0.0, SIDE_SPOT_Y_M, 0.0), "shoe2": (0.0, -SIDE_SPOT_Y_M, 0.0)}

    def _slot_world(self, scene, name: str) -> np.ndarray:
        """Where a shoe's sole centre sits when lying in its place in the box."""
        y = SHOE_SLOT_Y_M if name == "shoe1" else -SHOE_SLOT_Y_M
        return frames.to_world(scene.pb, self.bodies["box"], (0.0, y, BOX.wall_m + SOLE_HALF_Z_M))

    # ---- state --------------------------------------------------------------------------------------------
    def _lid_q(self, scene) -> float:
        return frames.joint_position(scene.pb, self.bodies["box"], self.lid_joint)

    def entity_poses(self, scene):
        pb = scene.pb
        box_pos, box_yaw = frames.base_pose_xyz_yaw(pb, self.bodies["box"])
        handle = frames.to_world(pb, self.bodies["box"], art.lid_handle_grasp_local(BOX, self._lid_q(scene)))
        poses = {"box": (box_pos, box_yaw), "lid_handle": (handle, box_yaw)}
        for name in ("shoe1", "shoe2"):
            poses[name] = frames.base_pose_xyz_yaw(pb, self.bodies[name])
        return poses

    def joint_values(self, scene) -> dict[str, float]:
        return {"lid.q": self._lid_q(scene)}

    def _shoe_place(self, scene, state: Mapping[str, float], name: str, grasped: bool) -> tuple[bool, bool]:
        """(in the box, on the table) for a released shoe."""
        if grasped:
            return False, False
        pos = position(state, name)
        local = frames.to_local(scene.pb, self.bodies["box"], pos)
        half_x, half_y = BOX.inner_x_m / 2, BOX.inner_y_m / 2
        inside = frames.point_in_local_box(local, (-half_x, -half_y, 0.0), (half_x, half_y, BOX.height_m))
        footprint = abs(local[0]) < half_x + BOX.wall_m + 0.01 and abs(local[1]) < half_y + BOX.wall_m + 0.01
        resting = abs(pos[2] - (scene.cfg.table_top_z_m + SOLE_HALF_Z_M)) < 0.01
        return inside, resting and not footprint

    def predicates(self, scene, state: Mapping[str, float]) -> dict[str, float]:
        out = {"open.box": float(state["lid.q"] >= OPEN_Q_RAD)}
        for name in ("shoe1", "shoe2"):
            grasped = self.grasped(scene, name)
            inside, on_table = self._shoe_place(scene, state, name, grasped)
            out[f"grasped.{name}"] = float(grasped)
            out[f"in.{name}.box"] = float(inside)
            out[f"on.{name}.table"] = float(on_table)
        return out

    # ---- expert pieces ------------------------------------------------------------------------------------
    def _safe_z(self, scene) -> float:
        return scene.cfg.table_top_z_m + BOX.height_m + 0.10

    def _open_lid_waypoints(self, scene) -> list[Waypoint]:
        pb, body = scene.pb, self.bodies["box"]
        handle = frames.to_world(pb, body, art.lid_handle_grasp_local(BOX, 0.0))
        arc = [frames.to_world(pb, body, art.lid_handle_grasp_local(BOX, q))
               for q in np.linspace(0.0, LID_OPENED_Q_RAD, 30)[1:]]
        # Leave upwards, clear of the lid's top edge, before going anywhere else.
        clear = arc[-1] + (0.0, 0.0, 0.08)
        waypoints = pick(handle, handle[2] + 0.08, tolerance_m=0.005, speed_m=0.012)
        waypoints += [Waypoint(tuple(p), gripper_open=False, speed_m=0.012) for p in arc[:-1]]
        waypoints += [Waypoint(tuple(arc[-1]), gripper_open=False, tolerance_m=0.01, speed_m=0.012, pause=True),
                      Waypoint(tuple(arc[-1]), gripper_open=True),
                      Waypoint(tuple(clear), tolerance_m=0.01)]
        return waypoints

    def _carry_waypoints(self, scene, sole_from_m, sole_to_m) -> list[Waypoint]:
        """Pick the shoe whose sole centre is at ``sole_from_m`` and set it down with its sole at ``sole_to_m``."""
        grasp = np.asarray(sole_from_m) + (0.0, 0.0, SHOE_GRASP_ABOVE_SOLE_M - SOLE_HALF_Z_M)
        release = np.asarray(sole_to_m) + (0.0, 0.0, SHOE_GRASP_ABOVE_SOLE_M - SOLE_HALF_Z_M + 0.01)
        return pick_and_place(grasp, release, self._safe_z(scene))

    def _shoe_sole(self, scene, name: str) -> np.ndarray:
        return np.asarray(scene.pb.getBasePositionAndOrientation(self.bodies[name])[0])

    def _shoe_goal(self, scene, name: str) -> np.ndarray:
        """Where the expert sets shoe ``name`` down (its sole centre)."""
        raise NotImplementedError

    def expert_waypoints(self, scene) -> list[Waypoint]:
        waypoints = self._open_lid_waypoints(scene)
        for name in ("shoe1", "shoe2"):
            waypoints += self._carry_waypoints(scene, self._shoe_sole(scene, name), self._shoe_goal(scene, name))
        return waypoints
