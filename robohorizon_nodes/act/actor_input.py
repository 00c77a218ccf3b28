"""What the actor reads: the RSSM state's features, and with agent.actor_obs the observation beside them.

With actor_obs the actor also reads the front tokens as the world model's encoder reads them (standardised with
agent.feat_standardize) and the previous action's xyz, the inputs on which behaviour cloning learns (docs/train.md:
an actor refitted by BC on the RSSM state reached 6-12% where the same fit on these inputs reached 22-38%). A
posterior step has the observed tokens; an imagined step has the decoder's reconstruction of them (the decoder's
target is the tokens as the encoder reads them, so both are in one unit) and the action just sampled. The critic
keeps reading the state alone. With agent.actor_state false as well the actor reads the observation input alone,
as the BC baseline does, and the state reaches it only through the critic's values in imagination.
"""

from __future__ import annotations

import torch
from torch import nn

from robohorizon_nodes.plan.rssm import standardized
from robohorizon_nodes.plan.world_model import WorldModel

PREV_ACTION_DIMS = 3   # xyz: the expert's gripper is a switch the state already tracks (BC: prev_action_gripper)


def actor_input_dim(feature_dim: int, feat_shape: tuple[int, int], cfg) -> int:
    """The actor's input width for the agent config ``cfg`` (its actor_state and actor_reads_obs)."""
    obs_dim = int(feat_shape[0]) * int(feat_shape[1]) + PREV_ACTION_DIMS if cfg.actor_reads_obs else 0
    return (feature_dim if cfg.actor_state else 0) + obs_dim


def observed(encoder: nn.Module, feat: torch.Tensor, prev_action: torch.Tensor) -> torch.Tensor:
    """Observed tokens (..., N, D) and the action that led to them (..., A) -> (..., N*D + 3); encoder: the world
    model's (its running moments standardise the tokens)."""
    return torch.cat([standardized(encoder, feat).flatten(-2), prev_action[..., :PREV_ACTION_DIMS]], -1)


def imagined(world_model: WorldModel, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """An imagined state's features (..., F) and the action that led there (..., A) -> (..., N*D + 3)."""
    return torch.cat([world_model.decoder(features).float(), action[..., :PREV_ACTION_DIMS]], -1)


def actor_input(features: torch.Tensor, obs: torch.Tensor | None, actor_state: bool = True) -> torch.Tensor:
    if obs is None:
        return features
    return torch.cat([features, obs.to(features.dtype)], -1) if actor_state else obs.to(features.dtype)
