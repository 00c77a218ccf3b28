"""Shared pieces of the actor/learner graph tests: one pair (sim_node + reward_node + actor_node) under
/robohorizon/pair<i>, a learner_node, and the real replay_node over a replay that already holds expert demos.

64 px: the test-only ``random:0`` encoder is the cpu sense preset's MAE (64 px, 16 tokens x 128).
"""

from __future__ import annotations

import functools

from rclpy.parameter import Parameter

from robohorizon_nodes import graph_names

RESOLUTION = 64
ENCODER = "random:0"
TASK = "phone_on_base"
REPLAY_OVERRIDES = {"augmented_copies": 1, "capacity_steps": 100_000, "min_size_to_sample": 8,
                    "stored_views": ["front"]}


def params(**values) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


@functools.lru_cache(maxsize=None)
def expert_demo(seed: int = 0):
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.scene import Scene

    with Scene(load_section("sim", preset="cpu", overrides={"resolution": RESOLUTION})) as scene:
        return rollout_expert(scene, TASK, seed)


def fill_demos(root, demos: int, serve_frames: bool = False, views=("front",), **overrides) -> None:
    """Expert demos into the replay at ``root`` with the replay core, as a run fills its demo pool first (a replay
    keeps the mode it was made in: ``serve_frames`` for a learner that trains the MAE online; ``views`` the cameras
    whose features it caches, replay_node's ``policy_views``)."""
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.data.replay import Replay
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter

    encoder = FrontEncoder.from_spec(ENCODER, views=views)
    replay = Replay(root, load_section("replay", preset="cpu", overrides=REPLAY_OVERRIDES | overrides), encoder,
                    KeyHorizonSegmenter.from_config(encoder.sense_cfg), max_delta_m=0.02, serve_frames=serve_frames)
    for seed in range(demos):
        replay.insert(expert_demo(seed), demo=True, key=f"demo-{seed}")


def make_replay(ros, tmp_path, demos: int = 1, **overrides):
    """branch greplay's replay_node at ``tmp_path/replay`` (``node.replay`` is its replay core); ``overrides``: more
    of its parameters (e.g. a small ``capacity_steps``)."""
    from robohorizon_nodes.nodes.replay_node import ReplayNode

    fill_demos(tmp_path / "replay", demos, overrides.get("serve_frames", False),
               overrides.get("policy_views", ("front",)),
               **{k: v for k, v in overrides.items() if k == "stored_views"})
    return ros.add(ReplayNode(context=ros.context, parameter_overrides=params(
        root=str(tmp_path / "replay"), mae_run=ENCODER, stats_period_s=0.0, **(REPLAY_OVERRIDES | overrides))))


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
                "train.graph_publish_every": 2, "log_every_s": 2.0}
    return ros.add(LearnerNode(context=ros.context, parameter_overrides=params(**(defaults | overrides))))


def labelled_demo_store(tmp_path_factory, num_demos: int = 3):
    """``num_demos`` labelled expert demos of the test task at 64 px, made as start_graph.sh prepares them."""
    from robohorizon_nodes.graph.demo_inputs import prepare_demo_store

    run = tmp_path_factory.mktemp("demos_run")
    return prepare_demo_store(TASK, None, run, RESOLUTION, num_demos=num_demos, printer=lambda _line: None)
