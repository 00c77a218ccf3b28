"""The behaviour (paper §3.5): stochastic actor, deterministic critic with a slow target, imagination from
posterior states with **per-start-state key-horizon lengths**, lambda-returns, and the auxiliary BC loss.

Horizon: a start state at step t may imagine only the steps left in its key-horizon, ``steps_to_horizon_end``,
capped by ``horizon_cap`` (with ``imagination: fixed`` every start imagines ``horizon_cap`` steps, as MV-MWM).
All starts imagine max(horizon) steps together; step k of start i counts only while k < horizon_i, and its
lambda-return bootstraps from the critic at its own last state s_{horizon_i}.

Index convention (as DreamerV3): imagined states s_0 (the posterior) .. s_H, actions a_k ~ pi(. | s_k) lead to
s_{k+1}, whose predicted reward r_{k+1} is the reward a_k earns. The lambda-return of the paper is then
    R_k = r_{k+1} + gamma * ((1 - lambda) v(s_{k+1}) + lambda R_{k+1})   for k + 1 < horizon,
    R_k = r_{k+1} + gamma * v(s_{k+1})                                     for k + 1 = horizon.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from robohorizon_nodes.act.actor_input import actor_input, imagined
from robohorizon_nodes.act.config import AgentConfig
from robohorizon_nodes.act.truncated_normal import TruncatedNormal
from robohorizon_nodes.plan.rssm import State, mlp
from robohorizon_nodes.plan.world_model import WorldModel
from robohorizon_nodes.sense.kmv_mae import symexp


def imagination_horizon(steps_to_horizon_end: torch.Tensor, cap: int, fixed: bool = False) -> torch.Tensor:
    """(B,) int steps left in each start state's key-horizon -> (B,) horizon in [1, cap]; with ``fixed`` (MV-MWM,
    AgentConfig.imagination "fixed") every start's horizon is ``cap`` whatever its key-horizon."""
    if fixed:
        return torch.full_like(steps_to_horizon_end, int(cap), dtype=torch.long)
    return steps_to_horizon_end.long().clamp(1, cap)


def horizon_mask(horizon: torch.Tensor, steps: int) -> torch.Tensor:
    """(B,) horizons -> (steps, B) float, 1 where imagination step k < horizon (k = 0 .. steps - 1)."""
    return (torch.arange(steps, device=horizon.device)[:, None] < horizon[None, :]).float()


def lambda_returns(reward: torch.Tensor, value: torch.Tensor, horizon: torch.Tensor, gamma: float,
                   lam: float) -> torch.Tensor:
    """reward (H, B) = r_1 .. r_H, value (H, B) = v(s_1) .. v(s_H), horizon (B,) in [1, H] -> returns (H, B)
    R_0 .. R_{H-1} (see the module docstring); entries with k >= horizon are 0."""
    steps = reward.shape[0]
    returns = torch.zeros_like(reward)
    next_return = torch.zeros_like(reward[0])
    for k in reversed(range(steps)):
        last = (k + 1 >= horizon).float()  # s_{k+1} is this start's last state: bootstrap from the critic
        ret = reward[k] + gamma * (last * value[k] + (1 - last) * ((1 - lam) * value[k] + lam * next_return))
        ret = ret * (k < horizon).float()
        returns[k] = ret
        next_return = ret
    return returns


class Actor(nn.Module):
    """pi(a | s): truncated normal on [-1, 1]^A, mean tanh, std (max - min) sigmoid + min (MV-MWM)."""

    def __init__(self, cfg: AgentConfig, feature_dim: int, action_dim: int):
        super().__init__()
        self.net = mlp(feature_dim, cfg.head_units, cfg.head_layers, 2 * action_dim)
        self.min_std, self.max_std = cfg.actor_min_std, cfg.actor_max_std

    def forward(self, features: torch.Tensor) -> TruncatedNormal:
        mean, std = self.net(features).float().chunk(2, -1)
        return TruncatedNormal(torch.tanh(mean), (self.max_std - self.min_std) * torch.sigmoid(std) + self.min_std)


class Critic(nn.Module):
    """v(s): (..., F) -> (...)."""

    def __init__(self, cfg: AgentConfig, feature_dim: int):
        super().__init__()
        self.net = mlp(feature_dim, cfg.head_units, cfg.head_layers, 1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.net(features).squeeze(-1).float()


def bc_loss(actor: Actor, features: torch.Tensor, action: torch.Tensor, is_demo: torch.Tensor,
            is_first: torch.Tensor, normalised: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """-ln pi(a_e | s_t) on demo transitions. features (T, B, F) of the posterior states (detached by the caller),
    action, is_demo, is_first (B, T, ...) batch layout. The expert action for s_t is action[:, t+1] (the batch
    stores at t+1 the action that led there, CONTRACT.md); valid where t and t+1 are demo steps of one episode.
    ``normalised``: the truncated normal's own log-density (True) or the untruncated one's (agent.bc_truncated_nll).
    Returns (loss, number of valid transitions)."""
    target = action[:, 1:].transpose(0, 1)  # (T-1, B, A)
    valid = (is_demo[:, :-1] & is_demo[:, 1:] & ~is_first[:, 1:]).transpose(0, 1).float()  # (T-1, B)
    count = valid.sum()
    nll = -actor(features[:-1]).log_prob(target, normalised=normalised)
    return (nll * valid).sum() / count.clamp(min=1), count


class Behavior(nn.Module):
    """actor_dim: the actor's input width (act/actor_input.py; = feature_dim unless agent.actor_obs)."""

    def __init__(self, cfg: AgentConfig, feature_dim: int, action_dim: int, actor_dim: int | None = None):
        super().__init__()
        self.cfg = cfg
        self.actor = Actor(cfg, feature_dim if actor_dim is None else actor_dim, action_dim)
        self.critic = Critic(cfg, feature_dim)
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.register_buffer("reward_magnitude", torch.ones(()))  # running mean of |imagined r|, starts at 1
        if cfg.return_norm:  # only then, so checkpoints without it keep loading
            self.register_buffer("return_range", torch.zeros(()))  # running 5-95 percentile spread, from 0

    def norm_state(self) -> dict[str, torch.Tensor]:
        """Copies of the running statistics an update moves (for undoing a skipped update)."""
        names = ("reward_magnitude", "return_range") if self.cfg.return_norm else ("reward_magnitude",)
        return {n: getattr(self, n).clone() for n in names}

    def restore_norm_state(self, saved: dict[str, torch.Tensor]) -> None:
        for name, value in saved.items():
            getattr(self, name).copy_(value)

    def update_target(self) -> None:
        self.target_critic.load_state_dict(self.critic.state_dict())

    def imagine(self, world_model: WorldModel, start: State, steps: int, generator: torch.Generator | None,
                start_obs: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """start: dict of (B, ...), start_obs (B, O) the starts' observation input with agent.actor_obs (else None)
        -> features (steps + 1, B, F) of s_0 .. s_steps, entropies (steps, B)."""
        state, obs = start, start_obs
        features = [world_model.rssm.features(state)]
        entropies = []
        for _ in range(steps):
            # gradient reaches the actor through the action only
            dist = self.actor(actor_input(features[-1], obs, self.cfg.actor_state).detach())
            entropies.append(dist.entropy())
            action = dist.rsample(generator)
            state = world_model.rssm.img_step(state, action, generator)
            features.append(world_model.rssm.features(state))
            if obs is not None:
                obs = imagined(world_model, features[-1], action)
        return torch.stack(features), torch.stack(entropies)

    def losses(self, world_model: WorldModel, start: State, steps_to_horizon_end: torch.Tensor,
               generator: torch.Generator | None, start_obs: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """start: dict of (B, ...) detached posterior states, steps_to_horizon_end (B,), start_obs (B, O) with
        agent.actor_obs -> (actor loss, critic loss, metrics). The world model's parameters must be frozen by the
        caller."""
        cfg = self.cfg
        horizon = imagination_horizon(steps_to_horizon_end, cfg.horizon_cap, fixed=cfg.imagination == "fixed")
        steps = int(horizon.max())
        mask = horizon_mask(horizon, steps)  # (H, B)
        features, entropy = self.imagine(world_model, start, steps, generator, start_obs)
        reward = symexp(world_model.reward(features[1:]))  # (H, B) reward units
        with torch.no_grad():
            mean_abs = (reward.abs() * mask).sum() / mask.sum()
            m = cfg.reward_norm_momentum
            self.reward_magnitude.copy_(m * self.reward_magnitude + (1 - m) * mean_abs)
        reward = reward / (self.reward_magnitude + 1e-8)
        value = self.target_critic(features[1:])
        returns = lambda_returns(reward, value, horizon, cfg.gamma, cfg.lam)
        # DreamerV2's weights
        discount = cfg.gamma ** torch.arange(steps, dtype=torch.float32, device=mask.device)[:, None]
        weight = (discount * mask).detach()
        total = weight.sum()
        objective = returns
        if cfg.return_norm:
            with torch.no_grad():
                valid = returns[mask > 0].float()
                spread = torch.quantile(valid, 0.95) - torch.quantile(valid, 0.05)
                d = cfg.return_norm_decay
                self.return_range.copy_(d * self.return_range + (1 - d) * spread)
            objective = returns / self.return_range.clamp(min=1.0)
        actor_loss = -(weight * (objective + cfg.entropy_scale * entropy)).sum() / total
        critic_pred = self.critic(features[:-1].detach())
        critic_loss = (weight * 0.5 * (critic_pred - returns.detach()).pow(2)).sum() / total
        metrics = {"imag_horizon_mean": horizon.float().mean(), "imag_return_mean": (returns * mask).sum() / mask.sum(),
                   "imag_reward_mean": (reward * mask).sum() / mask.sum(), "reward_magnitude": self.reward_magnitude,
                   "actor_entropy": (entropy * mask).sum() / mask.sum()}
        if cfg.return_norm:
            metrics["return_range"] = self.return_range
        return actor_loss, critic_loss, metrics
