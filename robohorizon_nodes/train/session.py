"""Wiring of one training run: its replay (the agent: train/agent_kinds.py; the demos: train/demos.py).

    kind = agent_kind("dreamer")
    learner_cfg = kind.config(train_cfg)
    learner, policy = kind.build(train_cfg, learner_cfg, feat_shape=(16, 128), max_delta_m=0.02, mae=encoder.model)
    replay = open_replay(run_dir / "replay", train_cfg, encoder, max_delta_m, **kind.replay_serving(learner_cfg))
    collector_encoder = policy.front_encoder or encoder      # agent.mae_online: the policy's (current) encoder
    demos.fill_demo_pool(replay, demos_dir, task, program, recognize_cfg)   # train/demos.py; idempotent
"""

from __future__ import annotations

import os
from pathlib import Path

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.replay import Replay
from robohorizon_nodes.data.replay_config import check_frames_replay
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter
from robohorizon_nodes.train.config import TrainConfig


def open_replay(root: str | os.PathLike, cfg: TrainConfig, encoder, max_delta_m: float,
                replay_overrides: dict | None = None, serve_frames: bool = False, serve_proprio: bool = False):
    """replay_overrides: fields of the `replay` section over its preset (an agent variant's). serve_frames /
    serve_proprio: see ``AgentKind.replay_serving`` (train/agent_kinds.py). With serve_frames the replay must store
    every view the MAE trains on (its multi-view batch comes from the replay): ValueError naming
    ``replay.stored_views`` if not."""
    replay_cfg = load_section("replay", preset=cfg.replay_preset,
                              overrides={**(replay_overrides or {}), "resolution": encoder.resolution})
    if serve_frames:
        check_frames_replay(replay_cfg, encoder.model, f"(preset {cfg.replay_preset!r})")
    segmenter = KeyHorizonSegmenter.from_config(load_section("sense"))
    return Replay(Path(root), replay_cfg, encoder, segmenter, max_delta_m, seed=cfg.seed, serve_frames=serve_frames,
                  serve_proprio=serve_proprio)

