"""The kinds of agent a run trains, one registry entry each, so the trainer, the CLI and the evaluation of saved runs
ask the entry instead of branching on the name.

    kind = agent_kind("dreamer")                       # ValueError naming the known kinds otherwise
    learner, policy = kind.build(train_cfg, feat_shape=(16, 128), max_delta_m=0.02, mae=encoder.model)
    kind.online                    # True: env steps and their updates follow the demo phase
    kind.demo_updates(train_cfg)   # the demo phase's length in updates
    kind.batch_shape(train_cfg)    # (sequences, steps) per batch, or None for the replay's own
    kind.replay_serving(train_cfg) # what its batches carry besides cached features
    kind.learner_class.load(path), kind.policy_class   # a saved run's agent

An agent *variant* (a results-table row: robohorizon, mv_mwm, ...) is config over one of these kinds
(train/variants.py); a new kind is one entry in ``AGENT_KINDS``.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Callable

from robohorizon_nodes.act.bc_agent import BCLearner, BCPolicy
from robohorizon_nodes.act.learner import Learner
from robohorizon_nodes.act.policy import Policy
from robohorizon_nodes.config import load_section
from robohorizon_nodes.train.config import TrainConfig


@dataclasses.dataclass(frozen=True)
class AgentKind:
    name: str
    description: str
    learner_class: type
    policy_class: type
    online: bool
    section: str                                      # the config section of its learner
    _build: Callable = dataclasses.field(repr=False)
    _demo_updates: Callable[[TrainConfig], int] = dataclasses.field(repr=False)
    _batch_shape: Callable = dataclasses.field(repr=False)
    _serving: Callable = dataclasses.field(repr=False)

    def build(self, cfg: TrainConfig, feat_shape: tuple[int, int], max_delta_m: float,
              agent_overrides: dict | None = None, mae=None, bc_overrides: dict | None = None):
        """(learner, policy) with CONTRACT.md's interface; the policy has random weights until ``load_weights``.
        ``agent_overrides`` / ``bc_overrides``: fields of the `agent` / `bc` section over its preset (an agent
        variant's, train/variants.py, or ``--agent-set``); each kind reads the one of its section. mae: the
        pretrained KMVMAE (the world model trains a copy of it with agent.mae_online; otherwise unused)."""
        return self._build(cfg, feat_shape, max_delta_m, agent_overrides, mae, bc_overrides)

    def demo_updates(self, cfg: TrainConfig) -> int:
        return int(self._demo_updates(cfg))

    def batch_shape(self, cfg: TrainConfig, agent_overrides: dict | None = None) -> tuple[int, int] | None:
        return self._batch_shape(cfg, agent_overrides)

    def replay_serving(self, cfg: TrainConfig, agent_overrides: dict | None = None) -> dict[str, bool]:
        """{serve_frames, serve_proprio} for session.open_replay."""
        return self._serving(cfg, agent_overrides)


def _agent_section(cfg: TrainConfig, overrides: dict | None):
    return load_section("agent", preset=cfg.agent_preset, overrides=overrides)


def _build_dreamer(cfg, feat_shape, max_delta_m, agent_overrides, mae, bc_overrides):
    agent_cfg = _agent_section(cfg, agent_overrides)
    if agent_cfg.mae_online and mae is None:
        raise ValueError(f"agent preset {cfg.agent_preset!r} sets mae_online: the world model needs the KMV-MAE")
    online = mae if agent_cfg.mae_online else None
    return (Learner(agent_cfg, feat_shape, cfg.seed, mae=copy.deepcopy(online)),
            Policy(agent_cfg, feat_shape, max_delta_m, seed=cfg.seed + 1,
                   mae_cfg=online.cfg if online is not None else None))


def _build_bc(cfg, feat_shape, max_delta_m, agent_overrides, mae, bc_overrides):
    # the one-cycle schedule spans the run's bc_updates unless the overrides set schedule_updates
    bc_cfg = load_section("bc", preset=cfg.bc_preset,
                          overrides={"schedule_updates": cfg.bc_updates} | dict(bc_overrides or {}))
    return BCLearner(bc_cfg, feat_shape, cfg.seed), BCPolicy(bc_cfg, feat_shape, max_delta_m, seed=cfg.seed + 1)


def _dreamer_batch(cfg, overrides):
    agent_cfg = _agent_section(cfg, overrides)
    return agent_cfg.batch_size, agent_cfg.seq_len


def _dreamer_serving(cfg, overrides):
    agent_cfg = _agent_section(cfg, overrides)
    return {"serve_frames": agent_cfg.mae_online, "serve_proprio": agent_cfg.proprio}


AGENT_KINDS: dict[str, AgentKind] = {
    "dreamer": AgentKind("dreamer", "world model + actor-critic + BC (the paper's Plan & Act)", Learner, Policy,
                         online=True, section="agent", _build=_build_dreamer,
                         _demo_updates=lambda cfg: cfg.pretrain_updates, _batch_shape=_dreamer_batch,
                         _serving=_dreamer_serving),
    "bc": AgentKind("bc", "behaviour cloning alone on the frozen features (the BC column)", BCLearner, BCPolicy,
                    online=False, section="bc", _build=_build_bc, _demo_updates=lambda cfg: cfg.bc_updates,
                    _batch_shape=lambda cfg, overrides: None,
                    _serving=lambda cfg, overrides: {"serve_frames": False, "serve_proprio": False}),
}


def agent_kind(name: str) -> AgentKind:
    try:
        return AGENT_KINDS[name]
    except KeyError:
        raise ValueError(f"agent must be one of {tuple(AGENT_KINDS)}, got {name!r}") from None
