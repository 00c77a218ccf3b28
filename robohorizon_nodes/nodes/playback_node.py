"""playback_node: replays a recorded MCAP through the driver contract (same topics/services as sim_node).

Parameters: ``recording`` (MCAP path, required), and the ``sim`` config section (``preset`` and every
SimConfig field, ros/params.py) of which ``max_delta_m`` / ``max_yaw_delta_rad`` are the limits it enforces
on actions. Reset(task, seed) serves recorded episode ``seed % n`` of that
task; each accepted action is answered with the next recorded observation; the last one is ``done``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from robohorizon_msgs.msg import MultiViewObservation
from robohorizon_nodes.driver.playback import RecordedEpisodes
from robohorizon_nodes.ros import convert
from robohorizon_nodes.ros.lockstep_driver_node import LockstepDriverNode
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters

_OBS_KEYS = ("images", "joint_names", "joint_pos", "joint_vel", "gripper_opening_m", "gripper_open", "camera_k")


class PlaybackNode(LockstepDriverNode):
    def __init__(self, **kwargs):
        super().__init__("playback_node", **kwargs)  # declares the sim config section: the action limits
        path = declare_node_parameters(self, {"recording": ""})["recording"]
        if not path:
            raise ValueError("playback_node needs -p recording:=<file.mcap>")
        self.recorded = RecordedEpisodes.from_mcap(path)
        self.steps: list[dict] = []
        self.start_serving()
        self.get_logger().info(f"playing {len(self.recorded)} episode(s) of {sorted(self.recorded.tasks)} "
                               f"from {path}")

    def _message(self, k: int) -> MultiViewObservation:
        o = self.steps[k]
        return convert.observation_to_msg(
            **{key: o[key] for key in _OBS_KEYS}, state=o["state"], episode_id=self.gate.episode_id, step_id=k,
            task=o["task"], done=k == len(self.steps) - 1, success=o["success"], stamp_ns=time.time_ns())

    def validate_reset(self, task: str) -> None:
        self.recorded.episode(task, 0)  # raises ValueError for a task the recording does not hold

    def reset_episode(self, task: str, seed: int):
        self.steps = self.recorded.episode(task, max(seed, 0))
        return self._message(0), f"{len(self.steps)} recorded steps"

    def apply_action(self, action: np.ndarray, yaw_delta_rad: float) -> MultiViewObservation:
        return self._message(self.gate.step_id + 1)


def main(argv=None) -> int:
    return run_node(PlaybackNode, argv)


if __name__ == "__main__":
    sys.exit(main())
