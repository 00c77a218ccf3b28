"""put_shoes_in_box (RLBench ``put_shoes_in_box.py``, paper horizon 5): open the box lid and put the shoes inside.

Analogue: the shoe box of ``sim/tasks/shoe_box.py`` (hinged lid with a drop handle), closed at the start, with
the two shoes lying on the table beside it, one on each side. The seed sets the box's place and yaw and
each shoe's place and yaw.

Stages: open the box -> grasp shoe1 -> shoe1 in the box -> grasp shoe2 -> shoe2 in the box.
"""

from __future__ import annotations

import numpy as np

from robohorizon_nodes.sim import frames
from robohorizon_nodes.sim.task import gripper_interface
from robohorizon_nodes.sim.task_spec import TaskSpec
from robohorizon_nodes.sim.tasks.shoe_box import (SHOE_TASK_CONDITIONS, SOLE_HALF_Z_M, ShoeBoxTask, shoe_interface,
                                                  shoe_predicates_interface, shoe_task_stages)


class PutShoesInBox(ShoeBoxTask):
    spec = TaskSpec(
        name="put_shoes_in_box",
        horizon=5,
        descriptions=("put the shoes in the box", "open the box lid and put the shoes inside",
                      "open the shoe box and place both shoes in it", "lift the box lid, then put each shoe into "
                      "the box", "grasp the handle of the lid to open the box, then pick up each shoe and put it "
                      "down inside the box"),
        objects=("box", "lid_handle", "shoe1", "shoe2"),
        conditions=SHOE_TASK_CONDITIONS + (
            "A shoe is considered in the box when its centre is inside the box and it is released.",
            "The task is considered successful when both shoe1 and shoe2 are in the box.",
        ),
        success_text="Both shoes are placed in the box.",
        stages=shoe_task_stages("put {shoe} in the box", "in.{shoe}.box", "box"),
        max_steps=350,
        state_interface=gripper_interface() + shoe_interface() + shoe_predicates_interface(),
    )
    success_when = ("in.shoe1.box", "in.shoe2.box")

    def build(self, scene, rng: np.random.Generator) -> None:
        self._build_box(scene, rng)
        box_yaw = frames.base_pose_xyz_yaw(scene.pb, self.bodies["box"])[1]
        for name, side in (("shoe1", 1.0), ("shoe2", -1.0)):
            # Beside the box, far enough out that the 21 cm wide hand reaching for a shoe clears the box.
            local = (rng.uniform(-0.03, 0.03), side * rng.uniform(0.26, 0.29), SOLE_HALF_Z_M + 0.001)
            self._make_shoe(scene, name, frames.to_world(scene.pb, self.bodies["box"], local),
                            box_yaw + rng.uniform(-0.25, 0.25))

    def _shoe_goal(self, scene, name: str) -> np.ndarray:
        return self._slot_world(scene, name)
