"""learner_node: the world model + actor-critic ``Learner`` (paper §3.4-3.5) trained from replay_node's batches.

Loop (a 5 ms timer; nothing blocks): one ``~/sample`` request is always in flight while the learner updates on the
previous batch (prefetch); demo-only batches for the first ``train.pretrain_updates`` updates, then one update
per ``train.train_ratio`` env steps, env steps being the replies' ``online_steps_inserted`` (online steps the
replay ever committed: monotonic through eviction and restarts, demos not counted; a batch that arrives early
waits, and a fresh one is asked for every ``wait_poll_s``). Every ``train.graph_publish_every`` updates it
publishes ``PolicyWeights`` on ``/robohorizon/policy`` (RELIABLE + TRANSIENT_LOCAL, depth 1; version from a durable
counter, so strictly increasing across restarts; each version's update count and env steps appended to
``run_dir/policy_versions.jsonl`` first, graph/policy_versions.py) and serves the latest through ``~/get_weights``.
Before every publish, every ``train.checkpoint_every`` updates and on shutdown it writes ``run_dir/learner.pt``
atomically (model, optimisers, RNG states, counters; never the replay) and resumes from it on start. The checkpoint
before a publish makes what a version holds durable before anyone can hold it, so a learner killed at any point
resumes no older than its newest version and a newer version never maps to fewer updates or env steps (cost at the
cpu preset: 50 MB, ~0.2 s per publish, measured at load 5.6). A learner whose checkpoint is gone publishes nothing
until its update count is back at the newest version's.

The cycle itself (requests, schedule, publish, checkpoint, resume) is graph/learner_cycle.py.

Parameters: ``run_dir``, ``sample_deadline_s`` (per request; retried with backoff), ``sample_parts`` (one batch
asked in that many equal requests, graph/split_sampler.py: frame batches over the replay's message cap),
``wait_poll_s``, ``log_every_s``; the ``agent`` section (``preset``, every AgentConfig field) and the ``train``
section with the prefix ``train.`` (``train.preset``, ``train.train_ratio``, ...; its ``agent_preset`` is not used
here).
The Learner is built at the first batch (its feature shape is the replay's) or from the checkpoint. With
``agent.mae_online`` the replay serves frames (its ``serve_frames``), ``mae_run`` names the pretrained KMV-MAE the
learner keeps training, and the published weights carry its front encoder (the actors encode with it).
"""

from __future__ import annotations

import sys

import torch
from rclpy.node import Node

from robohorizon_msgs.msg import PolicyWeights
from robohorizon_msgs.srv import GetWeights, SampleBatch
from robohorizon_nodes import graph_names
from robohorizon_nodes.config import ConfigError
from robohorizon_nodes.graph.learner_cycle import LearnerCycle
from robohorizon_nodes.graph.policy_bundle import bundle_fields
from robohorizon_nodes.graph.split_sampler import SplitSampler
from robohorizon_nodes.ros import qos
from robohorizon_nodes.ros.convert import fill_message
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters, declare_section
from robohorizon_nodes.ros.sample_batch import response_to_batch
from robohorizon_nodes.ros.service_call import DeadlineCall
from robohorizon_nodes.sense.front_encoder import FrontEncoder

PARAMETERS = {"run_dir": "runs/learner", "sample_deadline_s": 30.0, "wait_poll_s": 0.5, "log_every_s": 10.0,
              "mae_run": "", "sample_parts": 1}


class LearnerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("learner_node", namespace=kwargs.pop("namespace", graph_names.DEFAULT_NAMESPACE), **kwargs)
        self.agent_cfg = declare_section(self, "agent")
        self.train_cfg = declare_section(self, "train", prefix="train.")
        self.p = declare_node_parameters(self, PARAMETERS)
        if self.train_cfg.threads > 0:
            torch.set_num_threads(self.train_cfg.threads)
        load_mae = None
        if self.agent_cfg.mae_online:   # the MAE the learner keeps training, read only when no checkpoint has one
            if not self.p["mae_run"]:
                raise ConfigError("learner_node: agent.mae_online needs parameter mae_run (the pretrained KMV-MAE)")
            mae_run = self.p["mae_run"]

            def load_mae():
                return FrontEncoder.from_spec(mae_run).model
        self.latest: PolicyWeights | None = None
        self.sample = _SamplePort(self, self.p["sample_deadline_s"])
        sampler = SplitSampler(self.sample, self.p["sample_parts"])
        self.policy_pub = self.create_publisher(PolicyWeights, graph_names.POLICY, qos.LATCHED)
        self.create_service(GetWeights, graph_names.GET_WEIGHTS_SERVICE, self.on_get_weights)
        self.cycle = LearnerCycle(self.agent_cfg, self.train_cfg, self.p["run_dir"], sampler, self.emit,
                                  wait_poll_s=self.p["wait_poll_s"], log_every_s=self.p["log_every_s"],
                                  log=self.get_logger(), load_mae=load_mae)
        self.create_timer(0.005, self.cycle.tick)
        self.get_logger().info(f"learner_node ready: run_dir={self.cycle.run_dir} batch {self.agent_cfg.batch_size} "
                               f"x {self.agent_cfg.seq_len}, pretrain {self.schedule.pretrain_updates}, "
                               f"{self.schedule.train_ratio} env steps per update")

    # what tests and tools read of the learner's state
    @property
    def calls(self) -> int:
        return self.cycle.calls

    @property
    def env_steps(self) -> int:
        return self.cycle.env_steps

    @property
    def schedule(self):
        return self.cycle.schedule

    @property
    def versions(self):
        return self.cycle.versions

    def emit(self, bundle: dict, version: int) -> None:
        msg = fill_message(PolicyWeights(), bundle_fields(bundle, version, self.agent_cfg))
        msg.header.stamp = self.get_clock().now().to_msg()
        self.latest = msg
        self.policy_pub.publish(msg)

    def on_get_weights(self, request: GetWeights.Request, response: GetWeights.Response) -> GetWeights.Response:
        if self.latest is None or self.latest.version < max(int(request.min_version), 1):
            response.ok = False
            response.message = "no weights yet" if self.latest is None else \
                f"latest version {self.latest.version} < min_version {request.min_version}"
            return response
        response.ok, response.weights = True, self.latest
        return response

    def close(self) -> None:
        self.sample.call.cancel()
        self.cycle.close()


class _SamplePort:
    """replay_node's ``sample`` service as graph/learner_cycle.py sees it (deadline, backoff, decoded batches)."""

    def __init__(self, node: Node, deadline_s: float):
        self.call = DeadlineCall(node, SampleBatch, graph_names.REPLAY_SAMPLE, deadline_s)

    @property
    def idle(self) -> bool:
        return self.call.idle

    def ready(self) -> bool:
        return self.call.ready()

    def send(self, batch_size: int, seq_len: int, demo_only: bool) -> None:
        self.call.send(SampleBatch.Request(batch_size=batch_size, sequence_length=seq_len, seed=-1, clean=False,
                                           demo_only=demo_only))

    def poll(self):
        response = self.call.poll()
        if response is None:
            return None
        if not response.ok:
            self.call.fail(f"refused: {response.message}")
            return None
        try:
            return response_to_batch(response)
        except ValueError as exc:
            self.call.fail(f"malformed batch: {exc}")
            return None


def main(argv=None) -> int:
    return run_node(LearnerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
