"""take_shoes_out_of_box (RLBench ``take_shoes_out_of_box.py``, paper horizon 5): grasp the edge of the box lid
to open it, then grasp each shoe, lift it out of the shoe box and leave it on the table.

Analogue: the cardboard shoe box of ``sim/tasks/shoe_box.py`` (lid hinged along its back edge, a drop handle
on its front edge that the top-down gripper closes on; the expert swings the lid open to ~100 deg). Two shoes
(three boxes each: sole, upper, heel) lie side by side in the box. The box's hinge is on the robot's side, so
the robot reaches over the box for the handle and swings the lid towards itself; the open box then faces the
front camera. The seed sets the box's place and a small yaw, and jitters the shoes inside it. The shoes go
down on the table beside the box, each on its own side (``shoe1_spot``, ``shoe2_spot``: the place stages'
reach targets).

Stages: open the box -> grasp shoe1 -> shoe1 on the table -> grasp shoe2 -> shoe2 on the table.
"""

from __future__ import annotations

import numpy as np

from robohorizon_nodes.sim import frames
from robohorizon_nodes.sim.task import gripper_interface, object_interface
from robohorizon_nodes.sim.task_spec import TaskSpec
from robohorizon_nodes.sim.tasks.shoe_box import (SHOE_TASK_CONDITIONS, SOLE_HALF_Z_M, ShoeBoxTask, shoe_interface,
                                                  shoe_predicates_interface, shoe_task_stages)


class TakeShoesOutOfBox(ShoeBoxTask):
    spec = TaskSpec(
        name="take_shoes_out_of_box",
        horizon=5,
        descriptions=("take shoes out of box", "open the shoe box and take the shoes out",
                      "put the shoes found inside the box on the table", "pick up the shoes from the box and put "
                      "them down", "grasp the edge of the box lid to open it, then grasp each shoe, lift them up "
                      "out of the shoe box and leave them down on the table"),
        objects=("box", "lid_handle", "shoe1", "shoe2", "shoe1_spot", "shoe2_spot"),
        conditions=SHOE_TASK_CONDITIONS + (
            "A shoe is considered out of the box when it rests on the table outside the box, released; "
            "shoe1_spot and shoe2_spot mark free table space beside the box.",
            "The task is considered successful when both shoe1 and shoe2 are placed on the table.",
        ),
        success_text="Both shoes are placed on the table.",
        stages=shoe_task_stages("place {shoe} on the table", "on.{shoe}.table", "{shoe}_spot"),
        max_steps=350,
        state_interface=gripper_interface() + shoe_interface()
        + object_interface("shoe1_spot", "free table space beside the box on shoe1's side, on the table top")
        + object_interface("shoe2_spot", "free table space beside the box on shoe2's side, on the table top")
        + shoe_predicates_interface(),
    )
    success_when = ("on.shoe1.table", "on.shoe2.table")

    def entity_poses(self, scene):
        poses = super().entity_poses(scene)
        for name, spot in self._side_spots_local().items():
            poses[f"{name}_spot"] = (frames.to_world(scene.pb, self.bodies["box"], spot), poses["box"][1])
        return poses

    def build(self, scene, rng: np.random.Generator) -> None:
        self._build_box(scene, rng)
        for name in ("shoe1", "shoe2"):
            slot = self._slot_world(scene, name) + (rng.uniform(-0.01, 0.01), rng.uniform(-0.008, 0.008), 0.001)
            box_yaw = frames.base_pose_xyz_yaw(scene.pb, self.bodies["box"])[1]
            self._make_shoe(scene, name, slot, box_yaw + rng.uniform(-0.08, 0.08))
        # Where the expert sets the shoes down: on the table beside the box, each on its own side.
        self.table_spots = {name: frames.to_world(scene.pb, self.bodies["box"], np.add(spot, (0, 0, SOLE_HALF_Z_M)))
                            for name, spot in self._side_spots_local().items()}

    def _shoe_goal(self, scene, name: str) -> np.ndarray:
        return self.table_spots[name]
