"""slide_cabinet_open_and_place_cups (RLBench ``slide_cabinet_open_and_place_cups.py``, paper horizon 5):
grasping the left handle, open the cabinet, then pick up the cup and set it down inside the cabinet.

Analogue: a low two-compartment chest (``sim/articulated.py``) whose doors are on top: the left door slides
along the chest's -y axis over the fixed right door (joint ``left_door``, q in metres, 0 = closed). Its handle
is a vertical fin; the fingers close on it and push it sideways, so sliding needs no friction grip. RLBench's
doors are in the cabinet's front, which a top-down hand cannot reach into; a top opening keeps the task's
structure (handle, slide, place inside) within the MV-MWM action space. The cup (a cylinder) stands on the
table in front of the chest. The seed sets the chest's place and yaw and the cup's place.

Stages: grasp the left handle -> door slid open -> grasp the cup -> cup lifted above the chest -> cup in the
left compartment.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from robohorizon_nodes.sim import articulated as art
from robohorizon_nodes.sim import frames
from robohorizon_nodes.sim.shapes import create_body, cylinder
from robohorizon_nodes.sim.task import (Task, Waypoint, gripper_interface, object_interface, position,
                                        predicate_interface)
from robohorizon_nodes.sim.task_spec import Stage, TaskSpec
from robohorizon_nodes.sim.waypoints import lift, pick, place, straight_line

CABINET = art.SlidingCabinetGeometry()
CUP_RADIUS_M = 0.028
CUP_HALF_HEIGHT_M = 0.03
CUP_MASS_KG = 0.08
CUP_GRASP_ABOVE_CENTRE_M = 0.015   # grasp high on the cup so the hand stays above the doors when placing
SLIDE_M = 0.20                     # how far the expert slides the left door
OPEN_Q_M = 0.17                    # the left compartment counts as open from here
PLACE_Y_M = 0.11                   # cup's place in the left compartment (cabinet y), off the door side
DOOR_FRICTION_N = 1.0


class SlideCabinetOpenAndPlaceCups(Task):
    spec = TaskSpec(
        name="slide_cabinet_open_and_place_cups",
        horizon=5,
        descriptions=("put cup in left cabinet", "slide the cabinet open and place the cup inside",
                      "grasping the left handle, open the cabinet, then pick up the cup and set it down inside the "
                      "cabinet", "slide open the left door of the cabinet and put the cup in it",
                      "open the left side of the cabinet by sliding its door, then put the cup inside"),
        objects=("cabinet", "left_handle", "left_compartment", "cup"),
        conditions=(
            "The left handle is considered grasped when both fingers touch it while the gripper is closed.",
            f"The cabinet is considered open when left_door.q is at least {OPEN_Q_M} m.",
            "The cup is considered grasped when both fingers touch it while the gripper is closed.",
            "The cup is considered lifted when its bottom is above the cabinet's doors, or while it is held "
            "over the left compartment.",
            "The cup is considered in the cabinet when its centre is inside the left compartment and it is "
            "released.",
            "The task is considered successful when the cup is in the left compartment.",
        ),
        success_text="The cup is in the left cabinet.",
        stages=(
            Stage("grasp_left_handle", "grasp the left door's handle", done_when=("grasped.left_handle",),
                  reach=("gripper", "left_handle")),
            Stage("slide_open", "slide the left door open", done_when=("open.left_door",),
                  joint_target=("left_door.q", SLIDE_M)),
            Stage("grasp_cup", "grasp the cup", done_when=("grasped.cup",), reach=("gripper", "cup")),
            Stage("lift_cup", "lift the cup above the cabinet", done_when=("lifted.cup",),
                  reach=("cup", "left_compartment")),
            Stage("place_cup", "set the cup down inside the left compartment",
                  done_when=("in.cup.left_compartment",), reach=("cup", "left_compartment")),
        ),
        max_steps=300,
        state_interface=gripper_interface()
        + object_interface("cabinet", "the cabinet's floor centre")
        + object_interface("left_handle", "grasp point of the left door's handle (moves with the door)")
        + object_interface("left_compartment", "centre of the left compartment's floor")
        + object_interface("cup", "centre of the cup")
        + (("left_door.q", "m", "how far the left door is slid open (0 closed, 0.21 fully open)"),)
        + predicate_interface(
            ("grasped.left_handle", "both fingers hold the left door's handle"),
            ("open.left_door", f"left_door.q >= {OPEN_Q_M} m"),
            ("grasped.cup", "the cup is held by both fingers"),
            ("lifted.cup", "the cup's bottom is above the cabinet's doors, or it is held over the left compartment"),
            ("in.cup.left_compartment", "the cup's centre is inside the left compartment and it is released")),
    )
    success_when = ("in.cup.left_compartment",)

    def build(self, scene, rng: np.random.Generator) -> None:
        pb, top = scene.pb, scene.cfg.table_top_z_m
        cabinet_xy = (rng.uniform(0.08, 0.14), rng.uniform(-0.14, 0.0))
        self.bodies["cabinet"] = art.load_urdf_text(pb, art.sliding_cabinet_urdf(CABINET), (*cabinet_xy, top),
                                                    rng.uniform(-0.1, 0.1))
        frames.apply_joint_friction(pb, self.bodies["cabinet"], DOOR_FRICTION_N)
        self.door_joint = frames.joint_index(pb, self.bodies["cabinet"], "left_door")
        cup_local = (rng.uniform(-0.26, -0.20), rng.uniform(0.0, 0.20), CUP_HALF_HEIGHT_M + 0.001)
        self.bodies["cup"] = create_body(pb, [cylinder(CUP_RADIUS_M, 2 * CUP_HALF_HEIGHT_M,
                                                       rgba=(0.85, 0.85, 0.95, 1.0))], CUP_MASS_KG,
                                         frames.to_world(pb, self.bodies["cabinet"], cup_local),
                                         lateral_friction=scene.cfg.object_lateral_friction)

    def _door_q(self, scene) -> float:
        return frames.joint_position(scene.pb, self.bodies["cabinet"], self.door_joint)

    def _compartment_floor_local(self) -> np.ndarray:
        lo, hi = CABINET.left_compartment_local()
        return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])

    def entity_poses(self, scene):
        pb, cabinet = scene.pb, self.bodies["cabinet"]
        cab_pos, cab_yaw = frames.base_pose_xyz_yaw(pb, cabinet)
        handle_local = np.add(art.sliding_handle_local(CABINET), (0.0, -self._door_q(scene), 0.0))
        handle = frames.to_world(pb, cabinet, handle_local)
        return {"cabinet": (cab_pos, cab_yaw), "left_handle": (handle, cab_yaw),
                "left_compartment": (frames.to_world(pb, cabinet, self._compartment_floor_local()), cab_yaw),
                "cup": frames.base_pose_xyz_yaw(pb, self.bodies["cup"])}

    def joint_values(self, scene) -> dict[str, float]:
        return {"left_door.q": self._door_q(scene)}

    def predicates(self, scene, state: Mapping[str, float]) -> dict[str, float]:
        pb, cabinet = scene.pb, self.bodies["cabinet"]
        on_handle = self.grasped(scene, "cabinet", link=self.door_joint)   # the door link holds the handle
        cup_grasped = self.grasped(scene, "cup")
        cup = position(state, "cup")
        lo, hi = CABINET.left_compartment_local()
        local = frames.to_local(pb, cabinet, cup)
        inside = frames.point_in_local_box(local, lo, (hi[0], hi[1], hi[2] + 0.02))
        # Lifted over the cabinet: above the doors, or still held while being lowered into the compartment
        # (it can only have got there over the walls), so the stage does not undo itself on the way down.
        over_compartment = cup_grasped and frames.point_in_local_box(local[:2], lo[:2], hi[:2])
        lifted = cup[2] - CUP_HALF_HEIGHT_M > scene.cfg.table_top_z_m + CABINET.doors_top_z_m or over_compartment
        return {"grasped.left_handle": float(on_handle),
                "open.left_door": float(state["left_door.q"] >= OPEN_Q_M),
                "grasped.cup": float(cup_grasped),
                "lifted.cup": float(lifted),
                "in.cup.left_compartment": float(inside and not cup_grasped)}

    def expert_waypoints(self, scene) -> list[Waypoint]:
        pb, cabinet, top = scene.pb, self.bodies["cabinet"], scene.cfg.table_top_z_m
        handle_local = np.array(art.sliding_handle_local(CABINET))
        handle = frames.to_world(pb, cabinet, handle_local)
        slid = frames.to_world(pb, cabinet, handle_local + (0.0, -SLIDE_M, 0.0))
        cup = np.asarray(pb.getBasePositionAndOrientation(self.bodies["cup"])[0])
        grasp = cup + (0.0, 0.0, CUP_GRASP_ABOVE_CENTRE_M)
        floor = CABINET.left_compartment_local()[0][2]
        place_at = frames.to_world(pb, cabinet, (0.0, PLACE_Y_M, floor + CUP_HALF_HEIGHT_M + 0.006
                                              + CUP_GRASP_ABOVE_CENTRE_M))
        # Carry with the cup's bottom above the slid door's handle fin.
        carry_z = top + CABINET.doors_top_z_m + CABINET.handle_height_m + CUP_HALF_HEIGHT_M \
            - CUP_GRASP_ABOVE_CENTRE_M + 0.05
        up = np.array([0.0, 0.0, 0.08])
        return [
            *pick(handle, handle[2] + up[2], tolerance_m=0.005, speed_m=0.012),
            *straight_line(handle, slid, 0.01, gripper_open=False, tolerance_m=0.01, pause=True),
            Waypoint(tuple(slid), gripper_open=True),
            Waypoint(tuple(slid + up), tolerance_m=0.01),
            *pick(grasp, carry_z, above_tolerance_m=0.01),
            lift(grasp, carry_z, tolerance_m=0.01, pause=True),  # stage end (lifted.cup), no gripper change
            *place(place_at, carry_z, speed_m=0.012, retreat_m=place_at + up),
        ]
