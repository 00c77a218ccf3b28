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

Parameters: ``run_dir``, ``sample_deadline_s`` (per request; retried with backoff), ``wait_poll_s``,
``log_every_s``; the ``agent`` section (``preset``, every AgentConfig field) and the ``train`` section with the
prefix ``train.`` (``train.preset``, ``train.train_ratio``, ...; its ``agent_preset`` is not used here).
The Learner is built at the first batch (its feature shape is the replay's) or from the checkpoint.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import torch
from rclpy.node import Node

from robohorizon_msgs.msg import PolicyWeights
from robohorizon_msgs.srv import GetWeights, SampleBatch
from robohorizon_nodes import graph_names
from robohorizon_nodes.act.learner import Learner
from robohorizon_nodes.data.atomic import atomic_torch_save
from robohorizon_nodes.graph.durable_counter import DurableCounter
from robohorizon_nodes.graph.policy_bundle import bundle_fields
from robohorizon_nodes.graph.policy_versions import VERSIONS_FILE, PolicyVersionLog
from robohorizon_nodes.graph.run_record import check_graph_agent
from robohorizon_nodes.train.update_schedule import UpdateSchedule
from robohorizon_nodes.ros import qos
from robohorizon_nodes.ros.convert import fill_message
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters, declare_section
from robohorizon_nodes.ros.sample_batch import response_to_batch
from robohorizon_nodes.ros.service_call import DeadlineCall

PARAMETERS = {"run_dir": "runs/learner", "sample_deadline_s": 30.0, "wait_poll_s": 0.5, "log_every_s": 10.0}
CHECKPOINT = "learner.pt"


class LearnerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("learner_node", namespace=kwargs.pop("namespace", graph_names.DEFAULT_NAMESPACE), **kwargs)

        self.agent_cfg = declare_section(self, "agent")
        check_graph_agent(self.agent_cfg, "learner_node")
        self.train_cfg = declare_section(self, "train", prefix="train.")
        self.p = declare_node_parameters(self, PARAMETERS)
        if self.train_cfg.threads > 0:
            torch.set_num_threads(self.train_cfg.threads)
        self.run_dir = Path(self.p["run_dir"])
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.schedule = UpdateSchedule(self.train_cfg.pretrain_updates, self.train_cfg.train_ratio)
        self.versions = DurableCounter(self.run_dir / "policy_version.json")
        self.version_log = PolicyVersionLog(self.run_dir / VERSIONS_FILE)
        self.learner: Learner | None = None
        self.env_steps = 0
        self.batch = None                # the prefetched batch waiting for its update
        self.last_reply_t = 0.0
        self.latest: PolicyWeights | None = None
        self.stats = {"wait_s": 0.0, "update_s": 0.0, "t": time.monotonic(), "updates": 0}
        self._last_checkpoint = 0
        self._held_back = False          # publishing withheld: the version log is ahead of this learner

        self.sample = DeadlineCall(self, SampleBatch, graph_names.REPLAY_SAMPLE, self.p["sample_deadline_s"])
        self.policy_pub = self.create_publisher(PolicyWeights, graph_names.POLICY, qos.LATCHED)
        self.create_service(GetWeights, graph_names.GET_WEIGHTS_SERVICE, self.on_get_weights)
        if (self.run_dir / CHECKPOINT).is_file():
            self.learner = Learner.load(self.run_dir / CHECKPOINT)
            counters = torch.load(self.run_dir / CHECKPOINT, weights_only=False)["graph"]
            self.env_steps = int(counters["env_steps"])
            self._last_checkpoint = self.calls
            self.get_logger().info(f"resumed {self.run_dir / CHECKPOINT}: {self.calls} updates, env steps "
                                   f"{self.env_steps}, last version {self.versions.value}")
        newest = self.version_log.newest()
        if newest is not None:   # the replay's count only grows: it was at least this when that version went out
            self.env_steps = max(self.env_steps, int(newest["env_steps"]))
        if self.learner is not None:
            self.publish()
        self.create_timer(0.005, self.tick)
        self.get_logger().info(f"learner_node ready: run_dir={self.run_dir} batch {self.agent_cfg.batch_size} x "
                               f"{self.agent_cfg.seq_len}, pretrain {self.schedule.pretrain_updates}, "
                               f"{self.schedule.train_ratio} env steps per update")

    @property
    def calls(self) -> int:
        """Update calls so far (skipped non-finite ones too, as the one-process loop counts them)."""
        return 0 if self.learner is None else self.learner.updates + self.learner.skipped_updates

    def request(self, updates_done: int) -> None:
        req = SampleBatch.Request(batch_size=self.agent_cfg.batch_size, sequence_length=self.agent_cfg.seq_len,
                                  seed=-1, clean=False, demo_only=self.schedule.demo_only(updates_done))
        self.sample.send(req)

    def tick(self) -> None:
        now = time.monotonic()
        response = self.sample.poll()
        if response is not None:
            self.last_reply_t = now
            if response.ok:
                try:
                    self.batch, online_steps = response_to_batch(response)
                    self.env_steps = max(self.env_steps, online_steps)
                except ValueError as exc:
                    self.sample.fail(f"malformed batch: {exc}")
            else:
                self.sample.fail(f"refused: {response.message}")
        may = self.schedule.may_update(self.calls, self.env_steps)
        if self.sample.idle and self.sample.ready() and (
                self.batch is None or (not may and now - self.last_reply_t > self.p["wait_poll_s"])):
            self.request(self.calls + (1 if self.batch is not None else 0))
        if self.batch is None or not may:
            if may:
                self.stats["wait_s"] += now - self.stats.get("last_tick", now)
            self.stats["last_tick"] = now
            return
        batch, self.batch = self.batch, None
        if self.sample.idle and self.sample.ready():  # prefetch: the next batch is on its way during the update
            self.request(self.calls + 1)
        self.update(batch)
        self.stats["last_tick"] = time.monotonic()

    def update(self, batch: dict) -> None:
        t0 = time.monotonic()
        if self.learner is None:
            self.learner = Learner(self.agent_cfg, batch["feat"].shape[2:], self.train_cfg.seed)
        try:
            self.learner.update(batch)
        except ValueError as exc:  # a batch with NaN/inf: the learner changed nothing
            self.get_logger().warning(f"batch refused by the learner: {exc}")
            return
        self.stats["update_s"] += time.monotonic() - t0
        self.stats["updates"] += 1
        if self.calls % self.train_cfg.graph_publish_every == 0:
            self.publish()
        if self.calls - self._last_checkpoint >= self.train_cfg.checkpoint_every:
            self.checkpoint()
        self.log_progress()

    def publish(self) -> None:
        ahead = self.version_log.ahead_of(self.calls)
        if ahead is not None:
            if not self._held_back:
                self.get_logger().warning(f"not publishing: {self.calls} updates, behind version {ahead['version']} "
                                          f"at {ahead['updates']} updates (its checkpoint is gone); publishing again "
                                          f"once past it")
            self._held_back = True
            return
        self._held_back = False
        self.checkpoint()   # durable before the version can reach anyone (module docstring)
        bundle = self.learner.export_policy()
        msg = fill_message(PolicyWeights(), bundle_fields(bundle, self.versions.next(), self.agent_cfg))
        self.version_log.append(msg.version, self.calls, self.env_steps)  # before it goes out (policy_versions.py)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.latest = msg
        self.policy_pub.publish(msg)

    def checkpoint(self) -> None:
        if self.learner is None:
            return
        state = self.learner.state_dict()
        state["graph"] = {"env_steps": self.env_steps, "version": self.versions.value}
        atomic_torch_save(state, self.run_dir / CHECKPOINT)
        self._last_checkpoint = self.calls

    def on_get_weights(self, request: GetWeights.Request, response: GetWeights.Response) -> GetWeights.Response:
        if self.latest is None or self.latest.version < max(int(request.min_version), 1):
            response.ok = False
            response.message = "no weights yet" if self.latest is None else \
                f"latest version {self.latest.version} < min_version {request.min_version}"
            return response
        response.ok, response.weights = True, self.latest
        return response

    def log_progress(self) -> None:
        s, now = self.stats, time.monotonic()
        if now - s["t"] < self.p["log_every_s"]:
            return
        busy = s["wait_s"] + s["update_s"]
        self.get_logger().info(f"updates {self.calls} (+{s['updates']} in {now - s['t']:.0f} s), env steps "
                               f"{self.env_steps}, version {self.versions.value}, waiting for data "
                               f"{100 * s['wait_s'] / max(busy, 1e-9):.0f}% of the time")
        self.stats.update(wait_s=0.0, update_s=0.0, t=now, updates=0)

    def close(self) -> None:
        self.sample.cancel()
        self.checkpoint()


def main(argv=None) -> int:
    return run_node(LearnerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
