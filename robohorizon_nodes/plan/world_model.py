"""The world model with its loss (paper §3.4): encoder -> RSSM -> feature decoder + reward head.

    L^wm = -ln p(z_t | s_t) - ln p(r_t | s_t) + beta KL[q(s_t | s_{t-1}, a_{t-1}, z_t) || p(s_t | s_{t-1}, a_{t-1})]

with unit-variance Gaussians (MSE summed over the N x D feature dims; MSE on symlog reward) and DreamerV2's KL
balancing with free nats (``kl_balanced``). No continue head: success does not end episodes, so every imagined
step continues with discount gamma.
"""

from __future__ import annotations

import torch
from torch import nn

from robohorizon_nodes.plan.config import WorldModelConfig
from robohorizon_nodes.plan.rssm import RSSM, State, embed_dim, embed_observation, make_encoder, mlp, standardized
from robohorizon_nodes.sense.kmv_mae import symlog


def categorical_kl(lhs_logits: torch.Tensor, rhs_logits: torch.Tensor) -> torch.Tensor:
    """KL[lhs || rhs] of independent categoricals: (..., S, K) logits -> (...) summed over the S variables."""
    lhs_log = torch.log_softmax(lhs_logits.float(), -1)
    rhs_log = torch.log_softmax(rhs_logits.float(), -1)
    return (lhs_log.exp() * (lhs_log - rhs_log)).sum((-2, -1))


def kl_balanced(post_logits: torch.Tensor, prior_logits: torch.Tensor, balance: float,
                free_nats: float) -> tuple[torch.Tensor, torch.Tensor]:
    """DreamerV2's KL balancing: ``balance`` of the gradient trains the prior toward the posterior, the rest
    regularises the posterior; free nats clipped per (t, b) element, then averaged (MV-MWM: free_avg false).

        loss = balance * mean(max(KL[sg(q) || p], free)) + (1 - balance) * mean(max(KL[q || sg(p)], free))

    (..., S, K) logits -> (loss scalar, KL[q || p] per element (...) for logging).
    """
    train_prior = categorical_kl(post_logits.detach(), prior_logits)
    train_post = categorical_kl(post_logits, prior_logits.detach())
    loss = (balance * train_prior.clamp(min=free_nats).mean()
            + (1 - balance) * train_post.clamp(min=free_nats).mean())
    return loss, train_post.detach()


class WorldModel(nn.Module):
    def __init__(self, cfg: WorldModelConfig, feat_shape: tuple[int, int], action_dim: int):
        super().__init__()
        self.cfg = cfg
        self.tokens, self.dim = (int(x) for x in feat_shape)
        self.encoder = make_encoder(cfg, self.tokens, self.dim)
        self.rssm = RSSM(cfg, embed_dim(cfg, self.encoder), action_dim)
        feature_dim = self.rssm.feature_dim
        self.decoder = mlp(feature_dim, cfg.decoder_units, cfg.decoder_layers, self.tokens * self.dim)
        self.reward_head = mlp(feature_dim, cfg.head_units, cfg.head_layers, 1)

    def reward(self, features: torch.Tensor) -> torch.Tensor:
        """(..., F) -> (...) predicted symlog reward."""
        return self.reward_head(features).squeeze(-1).float()

    def loss(self, feat: torch.Tensor, action: torch.Tensor, reward: torch.Tensor, is_first: torch.Tensor,
             generator: torch.Generator | None = None,
             proprio: torch.Tensor | None = None) -> tuple[torch.Tensor, dict[str, torch.Tensor], State]:
        """feat (B, T, N, D), action (B, T, A), reward (B, T), is_first (B, T) bool, proprio (B, T, P) with
        agent.proprio (else None) -> (loss scalar, metrics of scalars, posterior states as dicts of (T, B, ...))."""
        cfg = self.cfg
        b, t = feat.shape[:2]
        if (proprio is not None) != cfg.proprio:
            raise ValueError(f"proprio: agent.proprio is {cfg.proprio} but proprio was "
                             f"{'given' if proprio is not None else 'not given'}")
        flat_proprio = None if proprio is None else proprio.flatten(0, 1)
        if self.training and self.encoder.feat_norm is not None:
            self.encoder.feat_norm.update(feat)
        embed = embed_observation(self.encoder, feat.flatten(0, 1), flat_proprio).view(b, t, -1).transpose(0, 1)
        post, prior = self.rssm.observe(embed, action.transpose(0, 1), is_first.transpose(0, 1), generator)
        features = self.rssm.features(post)  # (T, B, F)
        # The decoder reconstructs the tokens as the encoder reads them: standardised with agent.feat_standardize,
        # so every dimension weighs alike in the summed MSE rather than the high-variance ones.
        target = standardized(self.encoder, feat).transpose(0, 1).flatten(2)  # (T, B, N*D)
        feat_loss = (self.decoder(features).float() - target).pow(2).sum(-1).mean()
        reward_loss = (self.reward(features) - symlog(reward.transpose(0, 1))).pow(2).mean()
        kl_loss, kl = kl_balanced(post["logits"], prior["logits"], cfg.kl_balance, cfg.kl_free_nats)
        loss = cfg.feat_loss_scale * feat_loss + cfg.reward_loss_scale * reward_loss + cfg.kl_scale * kl_loss
        metrics = {"wm_loss": loss, "feat_loss": feat_loss, "reward_loss": reward_loss, "kl_loss": kl_loss,
                   "kl": kl.mean()}
        return loss, metrics, post
