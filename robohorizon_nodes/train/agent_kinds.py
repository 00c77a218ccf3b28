"""The kinds of agent a run trains, one registry entry each, so the trainer, the CLI and the evaluation of saved runs
ask the entry instead of branching on the name.

    kind = agent_kind("dreamer")                       # ValueError naming the known kinds otherwise
    learner_cfg = kind.config(train_cfg, agent_overrides, bc_overrides)   # its section, loaded once per run
    learner, policy = kind.build(train_cfg, learner_cfg, feat_shape=(16, 128), max_delta_m=0.02, mae=encoder.model)
    kind.online                       # True: env steps and their updates follow the demo phase
    kind.demo_updates(train_cfg)      # the demo phase's length in updates
    kind.batch_shape(learner_cfg)     # (sequences, steps) per batch, or None for the replay's own
    kind.replay_serving(learner_cfg)  # what its batches carry besides cached features
    kind.learner_class.load(path), kind.policy_class   # a saved run's agent
    policy = kind.policy_of(learner, max_delta_m)      # its exported weights in a CPU policy, as actors get them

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
from robohorizon_nodes.config import from_dict, load_section
from robohorizon_nodes.sense.config import SenseConfig
from robohorizon_nodes.train.config import TrainConfig


@dataclasses.dataclass(frozen=True)
class AgentKind:
    name: str
    description: str
    learner_class: type
    policy_class: type
    online: bool
    _config: Callable = dataclasses.field(repr=False)
    _build: Callable = dataclasses.field(repr=False)
    _demo_updates: Callable[[TrainConfig], int] = dataclasses.field(repr=False)
    _batch_shape: Callable = dataclasses.field(repr=False)
    _serving: Callable = dataclasses.field(repr=False)

    def config(self, cfg: TrainConfig, agent_overrides: dict | None = None, bc_overrides: dict | None = None):
        """The learner's config section over the run's preset for it. ``agent_overrides`` / ``bc_overrides``:
        fields of the `agent` / `bc` section (an agent variant's, train/variants.py, or ``--agent-set``); each kind
        reads the one of its section."""
        return self._config(cfg, agent_overrides, bc_overrides)

    def build(self, cfg: TrainConfig, learner_cfg, feat_shape: tuple[int, int], max_delta_m: float, mae=None):
        """(learner, policy) with CONTRACT.md's interface; the policy has random weights until ``load_weights``.
        mae: the pretrained KMVMAE (the world model trains a copy of it with agent.mae_online; otherwise unused)."""
        return self._build(cfg, learner_cfg, feat_shape, max_delta_m, mae)

    def demo_updates(self, cfg: TrainConfig) -> int:
        return int(self._demo_updates(cfg))

    def batch_shape(self, learner_cfg) -> tuple[int, int] | None:
        return self._batch_shape(learner_cfg)

    def policy_of(self, learner, max_delta_m: float, seed: int = 0):
        """A CPU policy holding ``learner``'s exported weights, as an actor gets them; under agent.mae_online with
        the front encoder the bundle carries (the MAE the learner trained), which that policy then acts on."""
        bundle = learner.export_policy()
        extra = {"mae_cfg": from_dict(SenseConfig, bundle["mae_config"], where="policy bundle")} \
            if "mae_config" in bundle else {}
        policy = self.policy_class(learner.cfg, learner.feat_shape, max_delta_m, seed=seed, **extra)
        policy.load_weights(bundle)
        return policy

    def replay_serving(self, learner_cfg) -> dict[str, bool]:
        """{serve_frames, serve_proprio} for session.open_replay."""
        return self._serving(learner_cfg)


def _dreamer_config(cfg, agent_overrides, bc_overrides):
    return load_section("agent", preset=cfg.agent_preset, overrides=agent_overrides)


def _bc_config(cfg, agent_overrides, bc_overrides):
    # the one-cycle schedule spans the run's bc_updates unless the overrides set schedule_updates
    return load_section("bc", preset=cfg.bc_preset,
                        overrides={"schedule_updates": cfg.bc_updates} | dict(bc_overrides or {}))


def _build_dreamer(cfg, agent_cfg, feat_shape, max_delta_m, mae):
    if agent_cfg.mae_online and mae is None:
        raise ValueError(f"agent preset {cfg.agent_preset!r} sets mae_online: the world model needs the KMV-MAE")
    online = mae if agent_cfg.mae_online else None
    return (Learner(agent_cfg, feat_shape, cfg.seed, mae=copy.deepcopy(online), device=cfg.device),
            Policy(agent_cfg, feat_shape, max_delta_m, seed=cfg.seed + 1,
                   mae_cfg=online.cfg if online is not None else None))


def _build_bc(cfg, bc_cfg, feat_shape, max_delta_m, mae):
    return (BCLearner(bc_cfg, feat_shape, cfg.seed, device=cfg.device),
            BCPolicy(bc_cfg, feat_shape, max_delta_m, seed=cfg.seed + 1))


AGENT_KINDS: dict[str, AgentKind] = {
    "dreamer": AgentKind("dreamer", "world model + actor-critic + BC (the paper's Plan & Act)", Learner, Policy,
                         online=True, _config=_dreamer_config, _build=_build_dreamer,
                         _demo_updates=lambda cfg: cfg.pretrain_updates,
                         _batch_shape=lambda agent_cfg: (agent_cfg.batch_size, agent_cfg.seq_len),
                         _serving=lambda agent_cfg: {"serve_frames": agent_cfg.mae_online,
                                                     "serve_proprio": agent_cfg.proprio}),
    "bc": AgentKind("bc", "behaviour cloning alone on the frozen features (the BC column)", BCLearner, BCPolicy,
                    online=False, _config=_bc_config, _build=_build_bc, _demo_updates=lambda cfg: cfg.bc_updates,
                    _batch_shape=lambda bc_cfg: None,
                    _serving=lambda bc_cfg: {"serve_frames": False, "serve_proprio": False}),
}


def agent_kind(name: str) -> AgentKind:
    try:
        return AGENT_KINDS[name]
    except KeyError:
        raise ValueError(f"agent must be one of {tuple(AGENT_KINDS)}, got {name!r}") from None
