"""actor_node: the policy at control time (paper §3.5) in lock-step with one driver (msgs/DRIVER_CONTRACT.md).

Per step: observation k (``observation``) -> frozen ``encode_front`` features (of every camera in ``policy_views``,
each encoded alone and stacked: sense/front_encoder.py) -> ``Policy.act`` -> action k
(``action``); the reward node's ``StepReward`` (``reward``) is attached by step id. An episode starts with the
driver's ``reset`` service (seed ``seed_base + episode_id``, episode ids from a durable counter so a restarted
actor never reuses one) and ends when the driver says ``done`` (or after ``max_episode_steps``); it then waits up to
``reward_wait_s`` for the last rewards, is cut into ``chunk_steps``-step chunks, spooled to disk and sent to
``/robohorizon/replay_node/insert`` (ros/chunk_sender.py: acked chunks leave the spool, the rest are retried with
backoff, also after a restart). While the replay's rate limiter refuses its inserts (``replay.rate_limit_inserts``)
the actor starts no new episode: the actors then run at the learner's update ratio instead of ahead of it. Nor does
it while ``pause_unacked_chunks`` chunks wait unacknowledged in its spool (the replay down or too slow), until the
replay has taken them all.
All names above are relative: a pair runs under ``/robohorizon/pair<i>``. The episode cycle (when to reset, resend,
abandon, finish, ship) is act/actor_cycle.py; this node hands it the reset service, the topics and the timer.

Weights: ``/robohorizon/policy`` (TRANSIENT_LOCAL) plus a ``/robohorizon/learner_node/get_weights`` poll every
``weights_poll_s``; loaded between episodes (or every ``swap_every_steps`` steps), only if the sha256 and the agent
config match (else ignored, logged once per kind). ``mode:=eval``: no exploration, nothing inserted; with
``eval_dir`` it runs periodic evaluation rounds instead of free episodes (graph/eval_rounds.py: the newest weights,
seeds ``train.eval_seed_base + i``, every ``train.eval_every`` learner env steps as ``learner_versions`` lists them;
records in ``eval_dir/metrics.jsonl``) and waits between rounds.
Until a driver answers ``reset`` the actor waits (its topics are up), logging that once.

Parameters: ``actor_id`` (default: the namespace's last part), ``mode`` (train | eval), ``task``, ``mae_run``
(a pretraining run or ``random:<seed>``), ``policy_views`` (the cameras the policy reads, ``train.policy_views``;
default ``[front]``, the paper's; the replay must encode the same ones), ``run_dir`` (spool + counters in
``run_dir/<actor_id>/``), ``chunk_steps``, ``spool_max_bytes``, ``spool_max_chunks``, ``pause_unacked_chunks`` (0 = keep collecting into the
spool whatever waits), ``seed_base``, ``policy_seed``, ``max_episode_steps``,
``reward_wait_s``, ``step_timeout_s``, ``service_deadline_s``, ``weights_poll_s``, ``swap_every_steps``,
``wait_for_weights``, ``threads``, ``eval_dir``, ``learner_versions``; and the ``sim`` section (resolution,
max_delta_m: the driver's), ``agent``, and with ``eval_dir`` the ``train`` section (prefix ``train.``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from rclpy.node import Node

from robohorizon_msgs.msg import Action, MultiViewObservation, StepReward
from robohorizon_msgs.srv import Reset
from robohorizon_nodes import graph_names
from robohorizon_nodes.act.policy import Policy
from robohorizon_nodes.config import ConfigError
from robohorizon_nodes.data.episode import check_online_encoder_views
from robohorizon_nodes.act.actor_cycle import ActorCycle, CycleSettings, ResetReply
from robohorizon_nodes.graph.chunk_spool import ChunkSpool
from robohorizon_nodes.graph.durable_counter import DurableCounter
from robohorizon_nodes.graph.eval_rounds import EvalRounds
from robohorizon_nodes.graph.policy_versions import PolicyVersionLog
from robohorizon_nodes.ros import convert, qos
from robohorizon_nodes.ros.chunk_sender import ChunkSender
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters, declare_section
from robohorizon_nodes.ros.service_call import DeadlineCall
from robohorizon_nodes.ros.weights_follower import WeightsFollower
from robohorizon_nodes.sense.front_encoder import FrontEncoder
from robohorizon_nodes.sense.kmv_mae import front_encoder_state
from robohorizon_nodes.sim.tasks import make_task

PARAMETERS = {"actor_id": "", "mode": "train", "task": "phone_on_base", "mae_run": "", "policy_views": ["front"],
              "run_dir": "runs/actors",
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
        actor_id = p["actor_id"] or self.get_namespace().rstrip("/").rsplit("/", 1)[-1] or "actor"
        explore = p["mode"] == "train"
        online = bool(self.agent_cfg.mae_online)   # the learner trains the MAE: act on the encoder it publishes
        try:
            encoder = FrontEncoder.from_spec(p["mae_run"], views=p["policy_views"])
            check_online_encoder_views(encoder.views, online)
        except ValueError as exc:
            raise ConfigError(f"actor_node: {exc}") from exc
        if encoder.resolution != self.sim_cfg.resolution:
            raise ConfigError(f"actor_node: mae_run {p['mae_run']} encodes {encoder.resolution} px, the driver "
                              f"sends sim.resolution {self.sim_cfg.resolution}")
        feat_shape = encoder.feat_shape
        self.policy = Policy(self.agent_cfg, feat_shape, self.sim_cfg.max_delta_m, seed=p["policy_seed"],
                             mae_cfg=encoder.sense_cfg if online else None)
        if online:      # until the first weights arrive, the pretrained encoder the learner starts from
            self.policy.nets["mae"].load_state_dict(front_encoder_state(encoder.model))
            encoder = self.policy.front_encoder
        self.weights = WeightsFollower(self, self.agent_cfg, self.policy, p["weights_poll_s"], p["service_deadline_s"])
        home = Path(p["run_dir"]) / actor_id
        self.episode_ids = DurableCounter(home / "episode_id.json")
        self.sender = None if not explore else ChunkSender(
            self, ChunkSpool(home / "spool", p["spool_max_bytes"], p["spool_max_chunks"]), actor_id,
            p["chunk_steps"], p["service_deadline_s"], pause_unacked_chunks=p["pause_unacked_chunks"])
        settings = CycleSettings(
            task=p["task"], resolution=self.sim_cfg.resolution, max_delta_m=self.sim_cfg.max_delta_m,
            actor_id=actor_id, explore=explore, seed_base=p["seed_base"], max_episode_steps=p["max_episode_steps"],
            reward_wait_s=p["reward_wait_s"], step_timeout_s=p["step_timeout_s"],
            swap_every_steps=p["swap_every_steps"], wait_for_weights=p["wait_for_weights"],
            descriptions=tuple(make_task(p["task"]).spec.descriptions) if p["task"] else ())
        self.action_pub = self.create_publisher(Action, graph_names.ACTION_TOPIC, qos.LOCKSTEP)
        self.cycle = ActorCycle(settings, encoder, self.policy, _DriverPort(self, p["service_deadline_s"]),
                                self.weights, self.episode_ids, decode=convert.msg_to_observation,
                                sender=self.sender, rounds=self.eval_rounds(p) if p["eval_dir"] else None,
                                log=self.get_logger())
        self.create_subscription(MultiViewObservation, graph_names.OBSERVATION_TOPIC,
                                 lambda m: self.cycle.on_observation(m.episode_id, m.step_id, m), qos.LOCKSTEP)
        self.create_subscription(StepReward, graph_names.REWARD_TOPIC, lambda m: self.cycle.on_reward(
            m.episode_id, m.step_id, m.reward, m.stage, m.program_sha256), qos.LOCKSTEP)
        self.create_timer(0.01, self.tick)
        self.get_logger().info(f"actor_node {actor_id} ready: mode={p['mode']} mae_run={p['mae_run']} "
                               f"policy_views {list(encoder.views)} feat {feat_shape}, waiting for the driver's "
                               f"reset service")

    @property
    def counts(self) -> dict[str, int]:
        return self.cycle.counts

    @property
    def state(self) -> str:
        return self.cycle.state

    @property
    def rounds(self) -> EvalRounds | None:
        return self.cycle.rounds

    def tick(self) -> None:
        self.weights.tick()
        self.cycle.tick()

    def eval_rounds(self, p: dict) -> EvalRounds:
        if p["mode"] != "eval" or not p["learner_versions"]:
            raise ConfigError("actor_node: eval_dir needs mode:=eval and learner_versions (the learner's "
                              "policy_versions.jsonl)")
        train_cfg = declare_section(self, "train", prefix="train.")
        return EvalRounds(p["eval_dir"], PolicyVersionLog(p["learner_versions"]), train_cfg,
                          make_task(p["task"]).spec.horizon)

    def close(self) -> None:
        if self.sender is not None:
            self.sender.close()


class _DriverPort:
    """The driver as act/actor_cycle.py sees it: the ``reset`` service (with deadline and backoff) and the
    ``action`` topic."""

    def __init__(self, node: ActorNode, deadline_s: float):
        self.node = node
        self.call = DeadlineCall(node, Reset, graph_names.RESET_SERVICE, deadline_s)

    @property
    def idle(self) -> bool:
        return self.call.idle

    def ready(self) -> bool:
        return self.call.ready()

    def send_reset(self, task: str, seed: int) -> bool:
        return self.call.send(Reset.Request(task=task, seed=seed))

    def poll_reset(self) -> ResetReply | None:
        response = self.call.poll()
        if response is None:
            return None
        return ResetReply(bool(response.ok), response.message, int(response.observation.episode_id),
                          response.observation)

    def reset_failed(self, why: str) -> None:
        self.call.fail(why)

    def publish_action(self, action: np.ndarray, episode_id: int, step_id: int) -> None:
        self.node.action_pub.publish(convert.action_to_msg(action, episode_id=episode_id, step_id=step_id))


def main(argv=None) -> int:
    return run_node(ActorNode, argv)


if __name__ == "__main__":
    sys.exit(main())
