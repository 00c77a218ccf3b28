"""empty_container (RLBench ``empty_container.py``, paper horizon 6): move all objects from the large container
and drop them into the smaller red one.

Analogue: a large grey bin holds three items (item1 a cube, item2 a cylinder, item3 a flat block); a small red
bin stands on the other side of the table. The bins' walls are low enough that the 21 cm wide hand stays above
them while the fingers reach an item. The seed sets which side each bin is on, the bins' places and yaws, and
the items' places (kept apart so the open fingers never land on a neighbour) and yaws.

Stages, one pair per item in order: grasp item1 -> item1 in the red bin -> grasp item2 -> ... -> item3 in it.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from robohorizon_nodes.sim import articulated as art
from robohorizon_nodes.sim import frames
from robohorizon_nodes.sim.placement import random_side, sample_apart
from robohorizon_nodes.sim.shapes import box, create_body, cylinder
from robohorizon_nodes.sim.task import (Task, Waypoint, gripper_interface, object_interface, position,
                                        predicate_interface)
from robohorizon_nodes.sim.task_spec import Stage, TaskSpec
from robohorizon_nodes.sim.waypoints import lift, over, pick

LARGE_INNER_M = (0.24, 0.30)      # x, y
LARGE_WALL_HEIGHT_M = 0.045
SMALL_INNER_M = (0.15, 0.15)
SMALL_WALL_HEIGHT_M = 0.05
WALL_M = 0.01
ITEM_HALF_HEIGHT_M = 0.02
ITEM_MASS_KG = 0.06
ITEMS = ("item1", "item2", "item3")
# Where in the red bin each item is dropped (bin frame, m): spread so they do not land on each other.
DROP_SLOTS_M = {"item1": (-0.035, 0.035), "item2": (0.035, -0.035), "item3": (0.035, 0.035)}
DROP_CLEARANCE_M = 0.025          # item bottom above the red bin's rim when released
DROP_COUNTS_FROM_M = 0.08         # a released item whose centre is this close above a rim counts as in the bin


def _item_parts(name: str):
    if name == "item1":
        return [box((0.02, 0.02, ITEM_HALF_HEIGHT_M), rgba=(0.20, 0.65, 0.25, 1.0))]
    if name == "item2":
        return [cylinder(0.02, 2 * ITEM_HALF_HEIGHT_M, rgba=(0.90, 0.75, 0.15, 1.0))]
    return [box((0.025, 0.0175, ITEM_HALF_HEIGHT_M), rgba=(0.20, 0.40, 0.85, 1.0))]


def _far_enough(xy, others) -> bool:
    """The open fingers (along y, 8 cm apart) and the pads (3.5 cm deep along x) miss every other item."""
    return all(abs(xy[0] - o[0]) > 0.065 or abs(xy[1] - o[1]) > 0.09 for o in others)


class EmptyContainer(Task):
    spec = TaskSpec(
        name="empty_container",
        horizon=6,
        descriptions=("empty the container in the to container", "move all objects from the large container "
                      "and drop them into the smaller red one", "clear all items from the large tray and put them "
                      "in the small red tray", "put all items from the big grey bin into the small red bin",
                      "take every object out of the large container and drop it into the red container"),
        objects=("large_container", "small_container") + ITEMS,
        conditions=(
            "Graspable objects are item1 (a green cube), item2 (a yellow cylinder) and item3 (a blue block).",
            "An item is considered grasped when both fingers touch it while the gripper is closed.",
            "An item is considered in the small container when it is released with its centre inside the red "
            "container's outline, at most 8 cm above its rim (so an item dropped into it counts while it falls).",
            "The task is considered successful when item1, item2 and item3 are all in the small red container.",
        ),
        success_text="All objects in the large container are placed in the small red container.",
        stages=tuple(
            stage for item in ITEMS for stage in (
                Stage(f"grasp_{item}", f"grasp {item} in the large container", done_when=(f"grasped.{item}",),
                      reach=("gripper", item)),
                Stage(f"drop_{item}", f"drop {item} into the small red container",
                      done_when=(f"in.{item}.small_container",), reach=(item, "small_container")))),
        max_steps=400,
        state_interface=gripper_interface()
        + object_interface("large_container", "the large grey container's floor centre")
        + object_interface("small_container", "the small red container's floor centre")
        + object_interface("item1", "centre of item1 (green cube)")
        + object_interface("item2", "centre of item2 (yellow cylinder)")
        + object_interface("item3", "centre of item3 (blue block)")
        + predicate_interface(*(
            pair for item in ITEMS for pair in (
                (f"grasped.{item}", f"{item} is held by both fingers"),
                (f"in.{item}.large_container", f"{item}'s centre is inside the large container, released"),
                (f"in.{item}.small_container", f"{item}'s centre is inside the small red container, released"),
            ))),
    )

    def build(self, scene, rng: np.random.Generator) -> None:
        pb, top = scene.pb, scene.cfg.table_top_z_m
        side = random_side(rng)
        large_xy = (rng.uniform(0.0, 0.08), side * rng.uniform(0.12, 0.17))
        small_xy = (rng.uniform(-0.16, -0.06), -side * rng.uniform(0.14, 0.22))
        self.bodies["large_container"] = art.load_urdf_text(
            pb, art.container_urdf(*LARGE_INNER_M, LARGE_WALL_HEIGHT_M, WALL_M, art.GREY_RGBA, "large_container"),
            (*large_xy, top), rng.uniform(-0.1, 0.1))
        self.bodies["small_container"] = art.load_urdf_text(
            pb, art.container_urdf(*SMALL_INNER_M, SMALL_WALL_HEIGHT_M, WALL_M, art.RED_RGBA, "small_container"),
            (*small_xy, top), rng.uniform(-0.3, 0.3))
        # Items: rejection-sample places inside the large bin, clear of its walls for the hand and fingers.
        half_x, half_y = LARGE_INNER_M[0] / 2 - 0.03, LARGE_INNER_M[1] / 2 - 0.065
        placed = sample_apart(rng, [((-half_x, half_x), (-half_y, half_y))] * len(ITEMS),
                              lambda xy, i, others: _far_enough(xy, others))
        for name, (x, y) in zip(ITEMS, placed):
            pos = frames.to_world(pb, self.bodies["large_container"], (x, y, WALL_M + ITEM_HALF_HEIGHT_M + 0.001))
            self.bodies[name] = create_body(pb, _item_parts(name), ITEM_MASS_KG, pos,
                                            yaw_rad=rng.uniform(-0.4, 0.4),
                                            lateral_friction=scene.cfg.object_lateral_friction)

    def entity_poses(self, scene):
        return {name: frames.base_pose_xyz_yaw(scene.pb, self.bodies[name]) for name in self.spec.objects}

    def _inside(self, scene, container: str, inner_m, height_m: float, pos) -> bool:
        """Centre within the bin's inner outline and below ``DROP_COUNTS_FROM_M`` above its rim: an item
        released over the bin counts as dropped in while it falls, so the stage does not flicker."""
        local = frames.to_local(scene.pb, self.bodies[container], pos)
        half = (inner_m[0] / 2, inner_m[1] / 2)
        return frames.point_in_local_box(local, (-half[0], -half[1], 0.0),
                                      (half[0], half[1], height_m + DROP_COUNTS_FROM_M))

    def predicates(self, scene, state: Mapping[str, float]) -> dict[str, float]:
        out = {}
        for item in ITEMS:
            grasped = self.grasped(scene, item)
            pos = position(state, item)
            out[f"grasped.{item}"] = float(grasped)
            out[f"in.{item}.large_container"] = float(
                not grasped and self._inside(scene, "large_container", LARGE_INNER_M, LARGE_WALL_HEIGHT_M, pos))
            out[f"in.{item}.small_container"] = float(
                not grasped and self._inside(scene, "small_container", SMALL_INNER_M, SMALL_WALL_HEIGHT_M, pos))
        return out

    def success(self, state: Mapping[str, float]) -> bool:
        # All in, and settled below the rim (not still falling in).
        rim_z = state["small_container.z"] + SMALL_WALL_HEIGHT_M
        return all(state[f"in.{item}.small_container"] > 0.5 and state[f"{item}.z"] < rim_z for item in ITEMS)

    def expert_waypoints(self, scene) -> list[Waypoint]:
        pb, top = scene.pb, scene.cfg.table_top_z_m
        safe_z = top + max(LARGE_WALL_HEIGHT_M, SMALL_WALL_HEIGHT_M) + 2 * ITEM_HALF_HEIGHT_M + 0.07
        drop_z = top + SMALL_WALL_HEIGHT_M + DROP_CLEARANCE_M + ITEM_HALF_HEIGHT_M
        waypoints: list[Waypoint] = []
        for item in ITEMS:
            grasp = np.asarray(pb.getBasePositionAndOrientation(self.bodies[item])[0]) + (0.0, 0.0, 0.002)
            drop = frames.to_world(pb, self.bodies["small_container"], (*DROP_SLOTS_M[item], 0.0))
            # Dropped from above the rim (straight from the lift, no stop over it), then back up.
            waypoints += [
                *pick(grasp, safe_z, above_tolerance_m=0.01), lift(grasp, safe_z, tolerance_m=0.01),
                Waypoint(over(drop, drop_z), gripper_open=False, tolerance_m=0.008),
                Waypoint(over(drop, drop_z), gripper_open=True),
                Waypoint(over(drop, safe_z), tolerance_m=0.01),
            ]
        return waypoints
