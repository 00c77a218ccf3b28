"""actor_node: the policy at control time (paper §3.5) in lock-step with one driver (msgs/DRIVER_CONTRACT.md).

Per step: observation k (``observation``) -> frozen ``encode_front`` features -> ``Policy.act`` -> action k
(``action``); the reward node's ``StepReward`` (``reward``) is attached by step id. An episode starts with the
driver's ``reset`` service (seed ``seed_base + episode_id``, episode ids from a durable counter so a restarted
actor never reuses one) and ends when the driver says ``done`` (or after ``max_episode_steps``); it then waits up to
``reward_wait_s`` for the last rewards, is cut into ``chunk_steps``-step chunks, spooled to disk and sent to
``/robohorizon/replay_node/insert`` (ros/chunk_sender.py: acked chunks leave the spool, the rest are retried with
backoff, also after a restart). While the replay's rate limiter refuses its inserts (``replay.rate_limit_inserts``)
the actor starts no new episode: the actors then run at the learner's update ratio instead of ahead of it. Nor does
it while ``pause_unacked_chunks`` chunks wait unacknowledged in its spool (the replay down or too slow), until the
replay has taken them all.
All names above are relative: a pair runs under ``/robohorizon/pair<i>``.

Weights: ``/robohorizon/policy`` (TRANSIENT_LOCAL) plus a ``/robohorizon/learner_node/get_weights`` poll every
``weights_poll_s``; loaded between episodes (or every ``swap_every_steps`` steps), only if the sha256 and the agent
config match (else ignored, logged once per kind). ``mode:=eval``: no exploration, nothing inserted; with
``eval_dir`` it runs periodic evaluation rounds instead of free episodes (graph/eval_rounds.py: the newest weights,
seeds ``train.eval_seed_base + i``, every ``train.eval_every`` learner env steps as ``learner_versions`` lists them;
records in ``eval_dir/metrics.jsonl``) and waits between rounds.
Until a driver answers ``reset`` the actor waits (its topics are up), logging that once.

Parameters: ``actor_id`` (default: the namespace's last part), ``mode`` (train | eval), ``task``, ``mae_run``
(a pretraining run or ``random:<seed>``), ``run_dir`` (spool + counters in ``run_dir/<actor_id>/``),
``chunk_steps``, ``spool_max_bytes``, ``spool_max_chunks``, ``pause_unacked_chunks`` (0 = keep collecting into the
spool whatever waits), ``seed_base``, ``policy_seed``, ``max_episode_steps``,
``reward_wait_s``, ``step_timeout_s``, ``service_deadline_s``, ``weights_poll_s``, ``swap_every_steps``,
``wait_for_weights``, ``threads``, ``eval_dir``, ``learner_versions``; and the ``sim`` section (resolution,
max_delta_m: the driver's), ``agent``, and with ``eval_dir`` the ``train`` section (prefix ``train.``).
"""

from __future__ import annotations

import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch
from rclpy.node import Node

from robohorizon_msgs.msg import Action, MultiViewObservation, StepReward
from robohorizon_msgs.srv import Reset
from robohorizon_nodes import graph_names
from robohorizon_nodes.act.control_step import act, encode_front
from robohorizon_nodes.act.policy import Policy
from robohorizon_nodes.config import ConfigError
from robohorizon_nodes.data.episode import episode_summary
from robohorizon_nodes.graph.chunk_spool import ChunkSpool
from robohorizon_nodes.graph.durable_counter import DurableCounter
from robohorizon_nodes.graph.episode_recorder import EpisodeRecorder
from robohorizon_nodes.graph.eval_rounds import EvalRounds
from robohorizon_nodes.graph.policy_versions import PolicyVersionLog
from robohorizon_nodes.ros import convert, qos
from robohorizon_nodes.ros.chunk_sender import ChunkSender
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters, declare_section
from robohorizon_nodes.ros.service_call import DeadlineCall
from robohorizon_nodes.ros.weights_follower import WeightsFollower
from robohorizon_nodes.sense.front_encoder import FrontEncoder
from robohorizon_nodes.sim.tasks import make_task

PARAMETERS = {"actor_id": "", "mode": "train", "task": "phone_on_base", "mae_run": "", "run_dir": "runs/actors",
              "chunk_steps": 100, "spool_max_bytes": 1 << 30, "spool_max_chunks": 10_000,
              # our choice: ~10-20 episodes of 100-200 steps (~100 MB at 64 px) on one policy while the replay is
              # away; a replay restart under load (35-44 s to serve again) spools about 8-16 chunks per actor
              "pause_unacked_chunks": 20, "seed_base": 1_000_000,
              "policy_seed": 0, "max_episode_steps": 0, "reward_wait_s": 2.0, "step_timeout_s": 5.0,
              "service_deadline_s": 30.0, "weights_poll_s": 10.0, "swap_every_steps": 0, "wait_for_weights": False,
              "threads": 1, "eval_dir": "", "learner_versions": ""}


class ActorNode(Node):
    def __init__(self, **kwargs):
        super().__init__("actor_node", namespace=kwargs.pop("namespace", graph_names.DEFAULT_NAMESPACE), **kwargs)
        self.sim_cfg = declare_section(self, "sim", prefix="sim.")
        self.agent_cfg = declare_section(self, "agent")
        p = self.p = declare_node_parameters(self, PARAMETERS)
        if p["mode"] not in ("train", "eval"):
            raise ValueError(f"mode must be 'train' or 'eval', got {p['mode']!r}")
        if p["threads"] > 0:
            torch.set_num_threads(p["threads"])
        self.actor_id = p["actor_id"] or self.get_namespace().rstrip("/").rsplit("/", 1)[-1] or "actor"
        self.explore = p["mode"] == "train"
        self.encoder = FrontEncoder.from_spec(p["mae_run"])
        if self.encoder.resolution != self.sim_cfg.resolution:
            raise ConfigError(f"actor_node: mae_run {p['mae_run']} encodes {self.encoder.resolution} px, the driver "
                              f"sends sim.resolution {self.sim_cfg.resolution}")
        feat_shape = self.encoder(np.zeros((1, self.encoder.resolution, self.encoder.resolution, 3), np.uint8)).shape
        self.policy = Policy(self.agent_cfg, feat_shape[1:], self.sim_cfg.max_delta_m, seed=p["policy_seed"])
        self.weights = WeightsFollower(self, self.agent_cfg, self.policy, p["weights_poll_s"], p["service_deadline_s"])
        home = Path(p["run_dir"]) / self.actor_id
        self.episode_ids = DurableCounter(home / "episode_id.json")
        self.sender = None if not self.explore else ChunkSender(
            self, ChunkSpool(home / "spool", p["spool_max_bytes"], p["spool_max_chunks"]), self.actor_id,
            p["chunk_steps"], p["service_deadline_s"], pause_unacked_chunks=p["pause_unacked_chunks"])
        self.rounds = None if not p["eval_dir"] else self.eval_rounds(p)
        self.reset_call = DeadlineCall(self, Reset, graph_names.RESET_SERVICE, p["service_deadline_s"])
        self.state, self.rec, self.driver_episode = "reset", None, -1
        self.last_action, self.last_action_t, self.resends, self.finish_by = None, 0.0, 0, 0.0
        self.counts = {"episodes": 0, "steps": 0, "rejected_observations": 0, "abandoned": 0, "no_rewards": 0}
        self.returns: deque[float] = deque(maxlen=100)   # recent episode returns (bounded)
        self.early_rewards: deque[StepReward] = deque(maxlen=16)

        self.action_pub = self.create_publisher(Action, graph_names.ACTION_TOPIC, qos.LOCKSTEP)
        self.create_subscription(MultiViewObservation, graph_names.OBSERVATION_TOPIC, self.on_observation,
                                 qos.LOCKSTEP)
        self.create_subscription(StepReward, graph_names.REWARD_TOPIC, self.on_reward, qos.LOCKSTEP)
        self.create_timer(0.01, self.tick)
        self.get_logger().info(f"actor_node {self.actor_id} ready: mode={p['mode']} mae_run={p['mae_run']} "
                               f"feat {feat_shape[1:]}, waiting for the driver's reset service")

    # ---- lock-step -------------------------------------------------------------------------------------------
    def tick(self) -> None:
        now = time.monotonic()
        if self.sender is not None:
            self.sender.pump()
        self.weights.tick()
        if self.state == "reset" and self.reset_call.idle and self.reset_call.ready():
            if self.p["wait_for_weights"] and self.weights.version == 0 and self.weights.pending is None:
                return
            if self.sender is not None and self.sender.backpressure:
                return  # rate limited, or too much unacknowledged: no new episode yet (chunk_sender.py)
            eval_seed = None if self.rounds is None else self.rounds.next_seed(self.weights.newest, self.weights.swap)
            if self.rounds is not None and eval_seed is None:
                return  # no evaluation due yet
            if self.rounds is None:
                self.weights.swap()
            eid = self.episode_ids.next()
            seed = self.p["seed_base"] + eid if eval_seed is None else eval_seed
            self.rec = EpisodeRecorder(eid, seed, self.description(seed), meta={
                "source": "policy", "explore": self.explore, "actor_id": self.actor_id,
                "policy_version": self.weights.version, "max_delta_m": self.sim_cfg.max_delta_m})
            if self.reset_call.send(Reset.Request(task=self.p["task"], seed=seed)):
                self.state, self.last_action, self.last_action_t = "resetting", None, now
        elif self.state == "resetting":
            response = self.reset_call.poll()
            if response is not None and response.ok:
                self.policy.reset()
                self.driver_episode, self.state = int(response.observation.episode_id), "step"
                for msg in self.early_rewards:
                    self.on_reward(msg)
                self.early_rewards.clear()
                self.take_observation(response.observation)
            elif response is not None or self.reset_call.idle:
                if response is not None:
                    self.reset_call.fail(f"reset refused: {response.message}")
                self.state = "reset"
        elif self.state == "step" and now - self.last_action_t > self.p["step_timeout_s"]:
            self.resends += 1
            if self.resends > 3 or self.last_action is None:  # driver gone or step 0 unusable: reset again
                self.get_logger().warning(f"no usable observation after {self.resends - 1} resent actions; "
                                          f"abandoning episode {self.rec.episode_id}")
                self.counts["abandoned"] += 1
                self.state = "reset"
            else:  # a lost action or a lost observation: the driver answers a repeat with the current one
                self.action_pub.publish(self.last_action)
                self.last_action_t = now
        elif self.state == "finish" and (not self.rec.missing_rewards() or now > self.finish_by):
            self.finish_episode()

    def eval_rounds(self, p: dict) -> EvalRounds:
        if p["mode"] != "eval" or not p["learner_versions"]:
            raise ConfigError("actor_node: eval_dir needs mode:=eval and learner_versions (the learner's "
                              "policy_versions.jsonl)")
        train_cfg = declare_section(self, "train", prefix="train.")
        return EvalRounds(p["eval_dir"], PolicyVersionLog(p["learner_versions"]), train_cfg,
                          make_task(p["task"]).spec.horizon)

    def description(self, seed: int) -> str:
        descriptions = make_task(self.p["task"]).spec.descriptions if self.p["task"] else ()
        return descriptions[seed % len(descriptions)] if descriptions else ""

    def on_observation(self, msg: MultiViewObservation) -> None:
        if self.state != "step" or msg.episode_id != self.driver_episode or msg.step_id != self.rec.next_step:
            return  # a repeat, the reset's own copy, or another episode's
        self.take_observation(msg)

    def take_observation(self, msg: MultiViewObservation) -> None:
        try:
            obs = convert.msg_to_observation(msg)
            if obs["images"]["front"].shape != (self.sim_cfg.resolution, self.sim_cfg.resolution, 3):
                raise ValueError(f"front image {obs['images']['front'].shape}, expected "
                                 f"{self.sim_cfg.resolution} px square rgb8")
            self.rec.add_observation(obs)
        except ValueError as exc:
            self.counts["rejected_observations"] += 1
            self.get_logger().warning(f"rejected observation {msg.episode_id}/{msg.step_id}: {exc}")
            return
        step = msg.step_id
        self.counts["steps"] += int(step > 0)
        limit = self.p["max_episode_steps"]
        if obs["done"] or (limit > 0 and step >= limit):
            self.state, self.finish_by = "finish", time.monotonic() + self.p["reward_wait_s"]
            return
        if self.p["swap_every_steps"] > 0 and step > 0 and step % self.p["swap_every_steps"] == 0:
            self.weights.swap()
        feat = encode_front(self.encoder, obs["images"]["front"])
        action = act(self.policy, feat, self.explore, obs["joint_pos"], obs["gripper_opening_m"]).astype(np.float64)
        self.rec.set_action(step, action)
        self.last_action = convert.action_to_msg(action, episode_id=self.driver_episode, step_id=step)
        self.action_pub.publish(self.last_action)
        self.last_action_t, self.resends = time.monotonic(), 0

    def on_reward(self, msg: StepReward) -> None:
        if self.rec is not None and msg.episode_id == self.driver_episode:
            self.rec.add_reward(msg.step_id, msg.reward, msg.stage)
            self.rec.meta.setdefault("reward_program_sha256", msg.program_sha256)
        elif msg.episode_id > self.driver_episode:  # step 0's reward can beat the reset's reply here
            self.early_rewards.append(msg)

    def finish_episode(self) -> None:
        self.state = "reset"
        missing = self.rec.missing_rewards()
        if missing:
            self.counts["no_rewards"] += 1
            self.get_logger().warning(f"episode {self.rec.episode_id}: no StepReward for {len(missing)} of "
                                      f"{len(self.rec)} steps within {self.p['reward_wait_s']} s (is reward_node "
                                      f"running with an active program?); not inserted")
            return
        episode = self.rec.build()
        self.counts["episodes"] += 1
        self.returns.append(float(episode.reward.sum()))
        if self.sender is not None:
            self.sender.ship(episode, self.rec.episode_id)
        row = None if self.rounds is None else self.rounds.record(episode_summary(episode))
        if row is not None:
            self.get_logger().info(f"evaluation of policy version {row['policy_version']:.0f}: {row['episodes']:.0f} "
                                   f"episodes, success {row['success_rate']:.2f}, return {row['return_mean']:.2f}")
        self.get_logger().info(f"episode {self.rec.episode_id}: {len(episode) - 1} steps, return "
                               f"{self.returns[-1]:.2f}, success {bool(episode.success.any())}, policy version "
                               f"{self.weights.version}" + (f", spool {len(self.sender.spool)}" if self.sender else ""))

    def close(self) -> None:
        if self.sender is not None:
            self.sender.close()


def main(argv=None) -> int:
    return run_node(ActorNode, argv)


if __name__ == "__main__":
    sys.exit(main())
