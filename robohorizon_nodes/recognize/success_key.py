"""Rewards on a driver without task state (a real robot): the human success key, and what to tell the user.

A reward program rates the privileged task state (``state_names`` / ``state_values``); a hardware driver publishes
none (msgs/DRIVER_CONTRACT.md), so reward_node cannot rate its observations. :data:`HARDWARE_REWARD_HELP` says
what such a run needs. :class:`SuccessKey` is the simplest of those: a person watching the arm marks the current
episode a success (reward_node's ``~/success`` std_srvs/Trigger service); from then on every step of that episode
is rated reward 1, stage 1 of 1, and every other step reward 0, stage 0 -- a sparse task success, nothing more.
"""

from __future__ import annotations

import dataclasses

PROGRAM_ID = "human_success_key"    # StepReward.program_sha256 of key-rated steps, so no one mistakes them for a program

HARDWARE_REWARD_HELP = (
    "observation {episode}/{step} carries no task state (a hardware driver such as franka_driver_node publishes "
    "none), so no reward program can rate it. A hardware run needs one of: (1) rewards recorded or learned "
    "offline and inserted with the episodes, (2) the world model's reward head (the learner's, trained on "
    "simulated demos) as the only reward, or (3) the human success key: start reward_node with "
    "-p success_key:=true (start_graph.sh --driver franka does) and press it with "
    "`ros2 service call {service} std_srvs/srv/Trigger` when the task is done.")


@dataclasses.dataclass
class SuccessKey:
    succeeded: set[int] = dataclasses.field(default_factory=set)
    current_episode: int | None = None
    last_step: int = 0

    def observe(self, episode_id: int, step_id: int) -> tuple[float, int]:
        """Note the latest observation; its (reward, stage)."""
        self.current_episode, self.last_step = int(episode_id), int(step_id)
        return (1.0, 1) if self.current_episode in self.succeeded else (0.0, 0)

    def press(self) -> tuple[bool, str]:
        """Mark the current episode a success; (ok, message)."""
        if self.current_episode is None:
            return False, "no episode observed yet: nothing to mark"
        if self.current_episode in self.succeeded:
            return True, f"episode {self.current_episode} was already marked a success"
        self.succeeded.add(self.current_episode)
        return True, f"episode {self.current_episode} marked a success at step {self.last_step}"
