"""sim_node: the PyBullet simulator as a lock-step robot driver (see msgs/DRIVER_CONTRACT.md).

Topics (relative to the node namespace, default /robohorizon): publishes ``observation``
(MultiViewObservation) after every reset and accepted action; subscribes ``action`` (Action).
Service ``reset`` (Reset). Parameters: ``task``, ``seed`` (seeds the generator used when a reset asks for
seed -1), ``reset_on_start``, and the ``sim`` config section: ``preset`` and every SimConfig field
(``-p resolution:=96``, ``-p front_camera.fov_deg:=50``; see ros/params.py).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from robohorizon_msgs.msg import MultiViewObservation
from robohorizon_nodes.ros import convert
from robohorizon_nodes.ros.lockstep_driver_node import LockstepDriverNode
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters

PARAMETERS = {"task": "phone_on_base", "seed": 0, "reset_on_start": False}


class SimNode(LockstepDriverNode):
    def __init__(self, **kwargs):
        super().__init__("sim_node", **kwargs)  # declares the sim config section: self.sim_cfg
        p = declare_node_parameters(self, PARAMETERS)

        from robohorizon_nodes.sim.scene import Scene  # pybullet only when the node really starts
        from robohorizon_nodes.sim.tasks import task_class

        self._task_class = task_class
        self.cfg = self.sim_cfg
        self.scene = Scene(self.cfg)
        self.task = p["task"]
        self.validate_reset(self.task)
        self._rng = np.random.default_rng(p["seed"])
        self.start_serving()
        self.get_logger().info(f"sim_node ready: task={self.task} resolution={self.cfg.resolution} "
                               f"max_delta_m={self.cfg.max_delta_m}")
        if p["reset_on_start"]:
            self.gate.start_episode()
            self.publish_observation(self.reset_episode(self.task, int(p["seed"]))[0])

    def validate_reset(self, task: str) -> None:
        if task:
            self._task_class(task)  # UnknownTaskError (a ValueError) names the known tasks

    def _message(self, obs) -> MultiViewObservation:
        return convert.observation_to_msg(
            images=obs.images, joint_names=obs.joint_names, joint_pos=obs.joint_pos, joint_vel=obs.joint_vel,
            gripper_opening_m=obs.gripper_opening_m, gripper_open=obs.gripper_open, state=obs.task_state,
            episode_id=self.gate.episode_id, step_id=obs.step_id, task=self.task, done=obs.done,
            success=obs.success, camera_k=obs.camera_k, stamp_ns=time.time_ns())

    def reset_episode(self, task: str, seed: int):
        self.task = task or self.task
        seed = seed if seed >= 0 else int(self._rng.integers(0, 2**31 - 1))
        return self._message(self.scene.reset(self.task, seed)), f"{self.task} seed {seed}"

    def apply_action(self, action: np.ndarray, yaw_delta_rad: float) -> MultiViewObservation:
        return self._message(self.scene.step(action, yaw_delta_rad=yaw_delta_rad))

    def close(self) -> None:
        self.scene.close()


def main(argv=None) -> int:
    return run_node(SimNode, argv)


if __name__ == "__main__":
    sys.exit(main())
