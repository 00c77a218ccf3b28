"""The ROS side every lock-step driver shares (msgs/DRIVER_CONTRACT.md): topics, the reset service, and the
accept/reject decision on each incoming action. A driver subclasses it and implements ``reset_episode`` and
``apply_action``; ``sim_node`` and ``playback_node`` are two such drivers. Every driver declares the ``sim``
config section as ROS parameters (``preset`` and every SimConfig field, ``ros/params.py``): its action limits
``max_delta_m`` / ``max_yaw_delta_rad`` are the contract's, whatever hardware is behind it.
"""

from __future__ import annotations

import numpy as np
from rclpy.node import Node

from robohorizon_msgs.msg import Action, MultiViewObservation
from robohorizon_msgs.srv import Reset
from robohorizon_nodes import graph_names
from robohorizon_nodes.driver.lockstep import LockstepGate
from robohorizon_nodes.ros import qos
from robohorizon_nodes.ros.params import declare_section


class LockstepDriverNode(Node):
    def __init__(self, name: str, **kwargs):
        super().__init__(name, namespace=kwargs.pop("namespace", graph_names.DEFAULT_NAMESPACE), **kwargs)
        self.sim_cfg = declare_section(self, "sim")
        self.gate = LockstepGate(self.sim_cfg.max_delta_m, self.sim_cfg.max_yaw_delta_rad)
        self.last_msg: MultiViewObservation | None = None
        self.obs_pub = self.create_publisher(MultiViewObservation, graph_names.OBSERVATION_TOPIC, qos.LOCKSTEP)

    def start_serving(self) -> None:
        """Subscribe to actions and offer ``reset``; call at the end of the subclass's ``__init__``."""
        self.create_subscription(Action, graph_names.ACTION_TOPIC, self.on_action, qos.LOCKSTEP)
        self.create_service(Reset, graph_names.RESET_SERVICE, self.on_reset)

    # ---- for subclasses -------------------------------------------------------------------------------------
    def reset_episode(self, task: str, seed: int) -> tuple[MultiViewObservation, str]:
        """Start a new episode (``self.gate.start_episode()`` already called); return the step-0 message
        (unpublished) and a human-readable summary. Raise ValueError for a bad task."""
        raise NotImplementedError

    def apply_action(self, action: np.ndarray, yaw_delta_rad: float) -> MultiViewObservation:
        """Apply an accepted (dx_m, dy_m, dz_m, gripper_open) action; return the next message (unpublished)."""
        raise NotImplementedError

    # ---- shared behaviour -----------------------------------------------------------------------------------
    def publish_observation(self, msg: MultiViewObservation) -> MultiViewObservation:
        self.obs_pub.publish(msg)
        self.last_msg = msg
        return msg

    def on_reset(self, request: Reset.Request, response: Reset.Response) -> Reset.Response:
        try:
            self.validate_reset(request.task)
        except ValueError as exc:
            response.ok, response.message = False, str(exc)
            return response
        self.gate.start_episode()
        msg, summary = self.reset_episode(request.task, int(request.seed))
        response.observation = self.publish_observation(msg)
        response.ok, response.message = True, f"episode {self.gate.episode_id}: {summary}"
        return response

    def validate_reset(self, task: str) -> None:
        """Raise ValueError if ``task`` cannot be reset to (before the episode counter moves)."""

    def extra_rejection(self, delta_m: tuple[float, float, float], yaw_delta_rad: float) -> str | None:
        """A driver's own reason to reject an action the contract's checks passed (hardware: workspace, cameras,
        a late action), or None. Called only for actions that passed the lock-step gate."""
        return None

    def reject(self, reason: str) -> None:
        self.get_logger().warning(f"rejected action: {reason}")
        if self.last_msg is not None:  # answer the actor so it never waits forever; state unchanged
            self.last_msg.status = f"rejected: {reason}"
            self.obs_pub.publish(self.last_msg)

    def on_action(self, msg: Action) -> None:
        delta = (msg.ee_delta_m.x, msg.ee_delta_m.y, msg.ee_delta_m.z)
        reason = self.gate.check(msg.episode_id, msg.step_id, delta, msg.yaw_delta_rad)
        if not reason:
            reason = self.extra_rejection(delta, msg.yaw_delta_rad)
            self.gate.rejected += int(bool(reason))
        if reason:
            self.reject(reason)
            return
        action = np.array([*delta, 1.0 if msg.gripper_open else 0.0])
        out = self.apply_action(action, msg.yaw_delta_rad)
        self.gate.advance(out.done)
        self.publish_observation(out)
