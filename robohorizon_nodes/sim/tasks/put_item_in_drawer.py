"""put_item_in_drawer (RLBench ``put_item_in_drawer.py``, paper horizon 4): open the middle drawer and place
the block inside of it.

Analogue: a three-drawer cabinet (``sim/articulated.py``) stands on the table with its drawers facing away
from the robot, towards the front camera (the paper's policy sees only the front view, which then shows the
drawer and the block going in); the robot reaches over the cabinet. Only the middle drawer slides (prismatic
joint ``middle_drawer``, q in metres, 0 = closed). Its T-shaped handle is what the top-down gripper closes on
and pulls straight out along the cabinet's -x axis. The block starts on the table beside the cabinet. The
seed sets the cabinet's place and a small yaw and the block's place.

Stages: grasp the handle -> drawer open (q >= ``OPEN_Q_M``) -> grasp the block -> block in the drawer.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from robohorizon_nodes.sim import articulated as art
from robohorizon_nodes.sim import frames
from robohorizon_nodes.sim.shapes import box, create_body
from robohorizon_nodes.sim.task import (Task, Waypoint, gripper_interface, object_interface, position,
                                        predicate_interface)
from robohorizon_nodes.sim.task_spec import Stage, TaskSpec
from robohorizon_nodes.sim.waypoints import lift, over, pick, place, straight_line

CABINET = art.DrawerCabinetGeometry()
BLOCK_HALF_M = 0.02
BLOCK_MASS_KG = 0.1
PULL_M = 0.16            # how far the expert pulls the drawer out
OPEN_Q_M = 0.12          # the drawer counts as open from here (the block then fits in the exposed part)
JOINT_FRICTION_N = 1.0


class PutItemInDrawer(Task):
    spec = TaskSpec(
        name="put_item_in_drawer",
        horizon=4,
        descriptions=("put the item in the middle drawer", "open the middle drawer and place the block inside",
                      "open the middle drawer and put the block in it",
                      "pull the middle drawer open, then put the block into it",
                      "grasp the handle of the middle drawer, pull it open and drop the block inside"),
        objects=("cabinet", "block"),
        conditions=(
            "The drawer handle is considered grasped when both fingers touch the middle drawer's handle while "
            "the gripper is closed.",
            f"The middle drawer is considered open when middle_drawer.q is at least {OPEN_Q_M} m.",
            "The block is considered grasped when both fingers touch it while the gripper is closed.",
            "The block is considered in the drawer when its centre is inside the middle drawer and it is "
            "released.",
            "The task is considered successful when the block is in the middle drawer.",
        ),
        success_text="The block is placed in the middle drawer.",
        stages=(
            Stage("grasp_handle", "grasp the middle drawer's handle", done_when=("grasped.middle_drawer_handle",),
                  reach=("gripper", "middle_drawer_handle")),
            Stage("open_drawer", "pull the middle drawer open", done_when=("open.middle_drawer",),
                  joint_target=("middle_drawer.q", PULL_M)),
            Stage("grasp_block", "grasp the block", done_when=("grasped.block",), reach=("gripper", "block")),
            Stage("place_block", "place the block in the middle drawer", done_when=("in.block.middle_drawer",),
                  reach=("block", "middle_drawer")),
        ),
        max_steps=300,
        state_interface=gripper_interface()
        + object_interface("cabinet", "the cabinet's floor centre")
        + object_interface("middle_drawer_handle", "grasp point of the middle drawer's handle (moves with it)")
        + object_interface("middle_drawer", "centre of the middle drawer's open part, at its inner floor")
        + object_interface("block", "centre of the block")
        + (("middle_drawer.q", "m", "how far the middle drawer is pulled out (0 closed, 0.19 fully out)"),)
        + predicate_interface(
            ("grasped.middle_drawer_handle", "both fingers hold the middle drawer's handle"),
            ("open.middle_drawer", f"middle_drawer.q >= {OPEN_Q_M} m"),
            ("grasped.block", "the block is held by both fingers"),
            ("in.block.middle_drawer", "the block's centre is inside the middle drawer and it is released")),
    )
    success_when = ("in.block.middle_drawer",)

    def build(self, scene, rng: np.random.Generator) -> None:
        top = scene.cfg.table_top_z_m
        # The cabinet faces away from the robot, towards the front camera, so the one view the policy sees
        # (paper: single-view control from the front camera) shows the drawer and the block going in; the
        # robot reaches over it. Small yaw only: the hand keeps its yaw and must clear the carcass front.
        cabinet_xy = (rng.uniform(-0.16, -0.11), rng.uniform(-0.06, 0.06))
        cabinet_yaw = np.pi + rng.uniform(-0.08, 0.08)
        self.bodies["cabinet"] = art.load_urdf_text(
            scene.pb, art.drawer_cabinet_urdf(CABINET), (*cabinet_xy, top), cabinet_yaw, fixed=True)
        frames.apply_joint_friction(scene.pb, self.bodies["cabinet"], JOINT_FRICTION_N)
        self.drawer_joint = frames.joint_index(scene.pb, self.bodies["cabinet"], "middle_drawer")
        # Beside the cabinet, on the robot's left, far enough that the 21 cm wide hand reaching for it clears
        # the carcass side, and level with the carcass' back half. On the robot's right, or beside the
        # cabinet's front, the Panda's forearm (link 5) hit the carcass while reaching down (measured: 11 of
        # 100 seeds failed that way).
        block_xy = (rng.uniform(-0.24, -0.14), cabinet_xy[1] + rng.uniform(0.285, 0.32))
        self.bodies["block"] = create_body(
            scene.pb, [box((BLOCK_HALF_M,) * 3, rgba=(0.15, 0.55, 0.85, 1.0))], BLOCK_MASS_KG,
            (*block_xy, top + BLOCK_HALF_M + 0.001), yaw_rad=rng.uniform(-0.3, 0.3),
            lateral_friction=scene.cfg.object_lateral_friction)

    # ---- state --------------------------------------------------------------------------------------------
    def _drawer_q(self, scene) -> float:
        return frames.joint_position(scene.pb, self.bodies["cabinet"], self.drawer_joint)

    def _open_part_local(self, q_m: float) -> np.ndarray:
        """Centre of the pulled-out part of the drawer at its inner floor, cabinet frame."""
        front_inner_x = CABINET.drawer_origin_x_m - CABINET.drawer_inner_depth_m / 2 - q_m
        carcass_front_x = -CABINET.depth_m / 2
        return np.array([(front_inner_x + carcass_front_x) / 2, 0.0, CABINET.middle_drawer_floor_z_m])

    def entity_poses(self, scene):
        pb, cabinet = scene.pb, self.bodies["cabinet"]
        cab_pos, cab_yaw = frames.base_pose_xyz_yaw(pb, cabinet)
        q = self._drawer_q(scene)
        handle = frames.to_world(pb, cabinet, np.add(art.drawer_handle_local(CABINET), (-q, 0.0, 0.0)))
        open_part = frames.to_world(pb, cabinet, self._open_part_local(q))
        block_pos, block_yaw = frames.base_pose_xyz_yaw(pb, self.bodies["block"])
        return {"cabinet": (cab_pos, cab_yaw), "middle_drawer_handle": (handle, cab_yaw),
                "middle_drawer": (open_part, cab_yaw), "block": (block_pos, block_yaw)}

    def joint_values(self, scene) -> dict[str, float]:
        return {"middle_drawer.q": self._drawer_q(scene)}

    def predicates(self, scene, state: Mapping[str, float]) -> dict[str, float]:
        pb, cabinet = scene.pb, self.bodies["cabinet"]
        on_handle = self.grasped(scene, "cabinet", link=self.drawer_joint)   # the drawer link holds the handle
        block_grasped = self.grasped(scene, "block")
        block = position(state, "block")
        lo, hi = CABINET.drawer_interior_local()
        inside = frames.point_in_local_box(frames.link_to_local(pb, cabinet, self.drawer_joint, block), lo, hi)
        return {"grasped.middle_drawer_handle": float(on_handle),
                "open.middle_drawer": float(state["middle_drawer.q"] >= OPEN_Q_M),
                "grasped.block": float(block_grasped),
                "in.block.middle_drawer": float(inside and not block_grasped)}

    # ---- expert -------------------------------------------------------------------------------------------
    def expert_waypoints(self, scene) -> list[Waypoint]:
        pb, cabinet = scene.pb, self.bodies["cabinet"]
        handle_local = np.array(art.drawer_handle_local(CABINET))
        handle = frames.to_world(pb, cabinet, handle_local)
        pulled = frames.to_world(pb, cabinet, handle_local + (-PULL_M, 0.0, 0.0))
        block = np.asarray(pb.getBasePositionAndOrientation(self.bodies["block"])[0])
        place_at = frames.to_world(pb, cabinet, self._open_part_local(PULL_M) + (0.0, 0.0, BLOCK_HALF_M + 0.012))
        top = scene.cfg.table_top_z_m
        up = np.array([0.0, 0.0, 0.10])
        # Every move between places happens above the cabinet's top: the robot reaches over the cabinet,
        # and no finger or carried block sweeps through the carcass or the drawer front.
        safe_z = top + CABINET.height_m + 0.05
        grasp = block + (0.0, 0.0, 0.002)
        return [
            *pick(handle, safe_z, above_tolerance_m=0.01, tolerance_m=0.005),
            *straight_line(handle, pulled, 0.01, gripper_open=False, tolerance_m=0.01, pause=True),
            Waypoint(tuple(pulled), gripper_open=True),
            Waypoint(over(pulled, safe_z), gripper_open=True, tolerance_m=0.01),
            *pick(grasp, safe_z, above_tolerance_m=0.01), lift(grasp, safe_z, tolerance_m=0.01),
            *place(place_at, safe_z, retreat_m=place_at + up, retreat_tolerance_m=None),
        ]
