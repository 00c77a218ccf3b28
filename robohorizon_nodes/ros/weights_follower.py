"""An actor's side of the learner's weights: ``/robohorizon/policy`` (TRANSIENT_LOCAL, so a late actor gets the
latest) plus a ``/robohorizon/learner_node/get_weights`` poll as the fallback; each candidate checked
(``graph/policy_bundle.WeightsCheck``: sha256, agent config, newer version; problems logged once per kind) and
held as ``pending`` until the actor calls :meth:`swap` at a point of its choosing (between episodes).

    weights = WeightsFollower(node, agent_cfg, policy, poll_s=10.0, deadline_s=30.0)
    weights.tick()          # from the node's timer: the get_weights poll
    weights.swap()          # load the pending weights into the policy, if any
    weights.version         # the version the policy runs (0 = its initial weights)
"""

from __future__ import annotations

import time

from rclpy.node import Node

from robohorizon_msgs.msg import PolicyWeights
from robohorizon_msgs.srv import GetWeights
from robohorizon_nodes import graph_names
from robohorizon_nodes.graph.policy_bundle import WeightsCheck, policy_bundle
from robohorizon_nodes.ros import qos
from robohorizon_nodes.ros.service_call import DeadlineCall


class WeightsFollower:
    def __init__(self, node: Node, agent_cfg, policy, poll_s: float, deadline_s: float):
        self.node, self.policy, self.poll_s = node, policy, float(poll_s)
        self.check = WeightsCheck(agent_cfg)
        self.pending: PolicyWeights | None = None
        self.call = DeadlineCall(node, GetWeights, graph_names.LEARNER_GET_WEIGHTS, deadline_s)
        self._next_poll = 0.0
        node.create_subscription(PolicyWeights, graph_names.POLICY, self.offer, qos.LATCHED)

    @property
    def version(self) -> int:
        return self.check.version

    @property
    def ignored(self) -> int:
        return self.check.ignored

    @property
    def newest(self) -> int:
        """The newest version held: the pending one if any, else the one the policy runs."""
        return max(self.check.version, self.pending.version if self.pending else 0)

    def offer(self, msg: PolicyWeights) -> None:
        if msg.version <= self.newest:
            return
        reason = self.check.reason(msg.version, msg.blob, msg.sha256, msg.config_yaml)
        if reason:
            if self.check.first_time(reason):
                self.node.get_logger().warning(f"ignoring policy weights: {reason} (logged once)")
            return
        self.pending = msg

    def swap(self) -> int:
        """Load the pending weights, if any; return the version the policy now runs."""
        if self.pending is not None:
            msg, self.pending = self.pending, None
            self.policy.load_weights(policy_bundle(msg.version, msg.blob, msg.sha256))
            self.check.version = int(msg.version)
        return self.check.version

    def tick(self) -> None:
        response = self.call.poll()
        if response is not None and response.ok:
            self.offer(response.weights)
        now = time.monotonic()
        if now >= self._next_poll and self.call.idle and self.call.ready():
            self._next_poll = now + self.poll_s
            self.call.send(GetWeights.Request(min_version=self.newest + 1))
