"""Shared pieces of the actor/learner graph tests: one pair (sim_node + reward_node + actor_node) under
/robohorizon/pair<i>, a learner_node, and a replay service.

``ReplayService`` is the stepping stone the brief allows until branch ``greplay``'s replay_node lands: ``~/insert``
(chunks reassembled per (actor_id, episode_id), an episode inserted into the replay core once its last chunk and
every earlier one are there; idempotent per chunk key) and ``~/sample`` over ``data/replay.Replay``.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter

from robohorizon_msgs.srv import InsertChunk, SampleBatch
from robohorizon_nodes import graph_names
from robohorizon_nodes.ros.convert import chunk_to_episode
from robohorizon_nodes.ros.sample_batch import batch_to_response

RESOLUTION = 32          # 4 tokens x 128 from the random-init cpu MAE; renders fast
ENCODER = "random:0"
TASK = "phone_on_base"


def params(**values) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


@functools.lru_cache(maxsize=None)
def expert_demo(seed: int = 0):
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.scene import Scene

    with Scene(load_section("sim", preset="cpu", overrides={"resolution": RESOLUTION})) as scene:
        return rollout_expert(scene, TASK, seed)


def open_replay(root, demos: int = 1):
    import robohorizon_nodes.data.replay_config  # noqa: F401
    import robohorizon_nodes.sense.config  # noqa: F401
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.data.replay import Replay
    from robohorizon_nodes.graph.front_encoder import front_encoder
    from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter

    cfg = load_section("replay", preset="cpu", overrides={"resolution": RESOLUTION, "augmented_copies": 1,
                                                          "capacity_steps": 100_000})
    replay = Replay(root, cfg, front_encoder(ENCODER, RESOLUTION), KeyHorizonSegmenter.from_config(
        load_section("sense")), max_delta_m=0.02)
    for seed in range(demos):
        replay.insert(expert_demo(seed), demo=True, key=f"demo-{seed}")
    return replay


class ReplayService(Node):
    def __init__(self, replay, **kwargs):
        super().__init__("replay_node", namespace=graph_names.DEFAULT_NAMESPACE, **kwargs)
        self.replay = replay
        self.parts: dict[tuple[str, int], dict[int, object]] = {}
        self.acked: set[tuple[str, int, int]] = set()
        self.create_service(InsertChunk, graph_names.INSERT_CHUNK_SERVICE, self.on_insert)
        self.create_service(SampleBatch, graph_names.SAMPLE_BATCH_SERVICE, self.on_sample)

    def on_insert(self, request, response):
        chunk = request.chunk
        key = (chunk.actor_id, int(chunk.episode_id), int(chunk.chunk_index))
        response.duplicate = key in self.acked
        parts = self.parts.setdefault(key[:2], {})
        parts[key[2]] = (chunk_to_episode(chunk), chunk.last_chunk)
        last = [i for i, (_, is_last) in parts.items() if is_last]
        if last and all(i in parts for i in range(last[0] + 1)):
            pieces = [parts[i][0] for i in range(last[0] + 1)]
            whole = dataclasses.replace(pieces[0], **{k: np.concatenate([p.arrays()[k] for p in pieces])
                                                      for k in pieces[0].arrays()})
            self.replay.insert(whole, demo=False, key=key[:2])
        self.acked.add(key)
        response.ok = True
        response.episodes, response.steps = len(self.replay), self.replay.num_steps()
        return response

    def on_sample(self, request, response):
        try:
            batch = self.replay.sample(request.batch_size or None, request.sequence_length or None,
                                       clean=request.clean, demo_only=request.demo_only)
        except RuntimeError as exc:
            response.ok, response.message = False, str(exc)
            return response
        return batch_to_response(batch, response, replay_steps=self.replay.num_steps("online"))


def make_pair(ros, index: int, tmp_path, **actor_params):
    """sim_node + reward_node (generating its gated program on start) + actor_node under /robohorizon/pair<i>."""
    from robohorizon_nodes.nodes.actor_node import ActorNode
    from robohorizon_nodes.nodes.reward_node import RewardNode
    from robohorizon_nodes.nodes.sim_node import SimNode

    ns = graph_names.pair_namespace(index)
    sim = ros.add(SimNode(context=ros.context, namespace=ns, parameter_overrides=params(
        resolution=RESOLUTION, max_steps=actor_params.pop("max_steps", 20), task=TASK)))
    reward = ros.add(RewardNode(context=ros.context, namespace=ns, parameter_overrides=params(
        run_dir=str(tmp_path / f"reward{index}"), task=TASK, generate_on_start=True)))
    defaults = {"mae_run": ENCODER, "run_dir": str(tmp_path / "actors"), "task": TASK, "preset": "tiny",
                "sim.resolution": RESOLUTION, "weights_poll_s": 1.0, "chunk_steps": 8, "reward_wait_s": 2.0}
    actor = ros.add(ActorNode(context=ros.context, namespace=ns,
                              parameter_overrides=params(**(defaults | actor_params))))
    return sim, reward, actor


def make_learner(ros, tmp_path, **overrides):
    from robohorizon_nodes.nodes.learner_node import LearnerNode

    defaults = {"run_dir": str(tmp_path / "learner"), "preset": "tiny", "train.preset": "tiny",
                "train.pretrain_updates": 3, "train.train_ratio": 4, "train.checkpoint_every": 10,
                "train.policy_sync_every": 2, "log_every_s": 2.0}
    return ros.add(LearnerNode(context=ros.context, parameter_overrides=params(**(defaults | overrides))))
