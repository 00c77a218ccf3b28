"""Networks of the world model (paper §3.4, DreamerV2's RSSM as in MV-MWM): MLPs, the LayerNorm GRU, discrete
latents, the RSSM, and the input encoder over the frozen KMV-MAE tokens.

A model state is a dict ``{"deter": (B, deter), "stoch": (B, stoch, classes) one-hot, "logits": same}``;
``features(state)`` = concat(flattened stoch, deter) is what every head reads.
"""

from __future__ import annotations

import torch
from torch import nn

from robohorizon_nodes.data.episode import PROPRIO_DIM
from robohorizon_nodes.plan.config import WorldModelConfig
from robohorizon_nodes.plan.running_norm import RunningNorm
from robohorizon_nodes.sense.vit import Block

State = dict[str, torch.Tensor]


def mlp(inp: int, units: int, layers: int, out: int | None) -> nn.Sequential:
    """``layers`` x (Linear, LayerNorm, ELU), then a Linear to ``out`` (omitted when out is None)."""
    mods: list[nn.Module] = []
    for i in range(layers):
        mods += [nn.Linear(inp if i == 0 else units, units), nn.LayerNorm(units), nn.ELU()]
    if out is not None:
        mods.append(nn.Linear(units if layers else inp, out))
    return nn.Sequential(*mods)


def sample_one_hot(logits: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """(..., K) logits -> (..., K) one-hot sample with straight-through gradients of the probabilities.

    Inverse CDF (cumsum + one uniform per variable): torch.multinomial was 27% of an RSSM step (FINDINGS.md).
    """
    probs = torch.softmax(logits.float(), -1)
    u = torch.rand(probs.shape[:-1] + (1,), generator=generator, dtype=probs.dtype, device=probs.device)
    index = (probs.cumsum(-1) < u).sum(-1, keepdim=True).clamp_(max=probs.shape[-1] - 1)
    sample = torch.zeros_like(probs).scatter_(-1, index, 1.0)
    return sample + probs - probs.detach()


def mode_one_hot(logits: torch.Tensor) -> torch.Tensor:
    """(..., K) logits -> (..., K) one-hot of the most likely class."""
    return torch.zeros_like(logits, dtype=torch.float32).scatter_(-1, logits.argmax(-1, keepdim=True), 1.0)


class LayerNormGRUCell(nn.Module):
    """DreamerV2's GRU: one Linear over [x, h] -> 3 x size, LayerNorm, update gate biased by ``update_bias``."""

    def __init__(self, inp: int, size: int, update_bias: float):
        super().__init__()
        self.linear = nn.Linear(inp + size, 3 * size, bias=False)
        self.norm = nn.LayerNorm(3 * size)
        self.update_bias = update_bias

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        reset, cand, update = self.norm(self.linear(torch.cat([x, h], -1))).chunk(3, -1)
        reset = torch.sigmoid(reset)
        cand = torch.tanh(reset * cand)
        update = torch.sigmoid(update + self.update_bias)
        return update * cand + (1 - update) * h


class RSSM(nn.Module):
    """Prior p(s_t | s_{t-1}, a_{t-1}) (``img_step``) and posterior q(s_t | s_{t-1}, a_{t-1}, e_t) (``obs_step``)."""

    def __init__(self, cfg: WorldModelConfig, embed_dim: int, action_dim: int):
        super().__init__()
        self.cfg = cfg
        self.stoch, self.classes, self.deter = cfg.stoch, cfg.classes, cfg.deter
        self.img_in = nn.Sequential(nn.Linear(cfg.stoch * cfg.classes + action_dim, cfg.hidden),
                                    nn.LayerNorm(cfg.hidden), nn.ELU())
        self.gru = LayerNormGRUCell(cfg.hidden, cfg.deter, cfg.gru_update_bias)
        self.img_out = mlp(cfg.deter, cfg.hidden, 1, cfg.stoch * cfg.classes)
        self.obs_out = mlp(cfg.deter + embed_dim, cfg.hidden, 1, cfg.stoch * cfg.classes)

    @property
    def feature_dim(self) -> int:
        return self.stoch * self.classes + self.deter

    def initial(self, batch: int, device: torch.device | str = "cpu") -> State:
        zeros = torch.zeros(batch, self.stoch, self.classes, device=device)
        return {"deter": torch.zeros(batch, self.deter, device=device), "stoch": zeros, "logits": zeros}

    @staticmethod
    def features(state: State) -> torch.Tensor:
        """(B, stoch * classes + deter)."""
        return torch.cat([state["stoch"].flatten(-2), state["deter"]], -1)

    def _latent(self, logits: torch.Tensor, generator: torch.Generator | None,
                sample: bool) -> tuple[torch.Tensor, torch.Tensor]:
        logits = logits.float().view(*logits.shape[:-1], self.stoch, self.classes)
        return logits, (sample_one_hot(logits, generator) if sample else mode_one_hot(logits))

    def img_step(self, prev: State, prev_action: torch.Tensor, generator: torch.Generator | None = None,
                 sample: bool = True) -> State:
        """Prior: (B, ...) state, (B, A) action -> next state."""
        x = self.img_in(torch.cat([prev["stoch"].flatten(-2), prev_action], -1))
        deter = self.gru(x, prev["deter"]).float()
        logits, stoch = self._latent(self.img_out(deter), generator, sample)
        return {"deter": deter, "stoch": stoch, "logits": logits}

    def obs_step(self, prev: State, prev_action: torch.Tensor, embed: torch.Tensor,
                 generator: torch.Generator | None = None, sample: bool = True) -> tuple[State, State]:
        """Posterior and prior: (B, ...) state, (B, A) action, (B, E) embedding -> (post, prior)."""
        prior = self.img_step(prev, prev_action, generator, sample)
        logits, stoch = self._latent(self.obs_out(torch.cat([prior["deter"], embed], -1)), generator, sample)
        return {"deter": prior["deter"], "stoch": stoch, "logits": logits}, prior

    def observe(self, embed: torch.Tensor, action: torch.Tensor, is_first: torch.Tensor,
                generator: torch.Generator | None = None) -> tuple[State, State]:
        """embed (T, B, E), action (T, B, A) (the action that led to step t), is_first (T, B) bool ->
        posts and priors as dicts of (T, B, ...). The state is reset to ``initial`` where is_first."""
        steps, batch = embed.shape[:2]
        state = self.initial(batch, embed.device)
        posts, priors = [], []
        for t in range(steps):
            keep = (~is_first[t]).float()
            state = {k: v * keep.view(-1, *([1] * (v.ndim - 1))) for k, v in state.items()}
            post, prior = self.obs_step(state, action[t] * keep[:, None], embed[t], generator)
            posts.append(post)
            priors.append(prior)
            state = post
        stack = lambda seq: {k: torch.stack([s[k] for s in seq]) for k in seq[0]}  # noqa: E731
        return stack(posts), stack(priors)


class FlattenEncoder(nn.Module):
    """(B, N, D) tokens -> (B, units): flatten + MLP (LayerNorm, ELU)."""

    def __init__(self, cfg: WorldModelConfig, tokens: int, dim: int):
        super().__init__()
        self.feat_norm = RunningNorm(tokens * dim) if cfg.feat_standardize else None
        self.net = mlp(tokens * dim, cfg.encoder_units, cfg.encoder_layers, None)
        self.out_dim = cfg.encoder_units

    def forward(self, feat: torch.Tensor) -> torch.Tensor:
        return self.net(standardized(self, feat).flatten(-2))


class AttentionPoolEncoder(nn.Module):
    """MV-MWM's input: (B, N, D) -> Dense to width + learned token embeddings -> blocks -> LayerNorm -> mean."""

    def __init__(self, cfg: WorldModelConfig, tokens: int, dim: int):
        super().__init__()
        w = cfg.attention_width
        self.feat_norm = RunningNorm(tokens * dim) if cfg.feat_standardize else None
        self.proj = nn.Linear(dim, w)
        self.token_embed = nn.Parameter(torch.randn(tokens, w) * 0.02)
        self.blocks = nn.Sequential(*[Block(w, cfg.attention_heads, 4.0) for _ in range(cfg.attention_blocks)])
        self.norm = nn.LayerNorm(w)
        self.out_dim = w

    def forward(self, feat: torch.Tensor) -> torch.Tensor:
        return self.norm(self.blocks(self.proj(standardized(self, feat)) + self.token_embed)).mean(-2)


def standardized(encoder: nn.Module, feat: torch.Tensor) -> torch.Tensor:
    """(..., N, D) tokens as the encoder reads them: standardised per dimension with agent.feat_standardize."""
    if encoder.feat_norm is None:
        return feat
    return encoder.feat_norm(feat.flatten(-2)).view(feat.shape)


def make_encoder(cfg: WorldModelConfig, tokens: int, dim: int) -> nn.Module:
    return (FlattenEncoder if cfg.encoder == "flatten" else AttentionPoolEncoder)(cfg, tokens, dim)


def embed_dim(cfg: WorldModelConfig, encoder: nn.Module) -> int:
    """Width of the RSSM's observation embedding: the token encoder's, plus the proprioception with agent.proprio."""
    return encoder.out_dim + (PROPRIO_DIM if cfg.proprio else 0)


def embed_observation(encoder: nn.Module, feat: torch.Tensor, proprio: torch.Tensor | None) -> torch.Tensor:
    """(B, N, D) tokens [and (B, PROPRIO_DIM) proprioception] -> (B, embed_dim) the RSSM's observation input.
    Proprioception is concatenated as it is (radians / metres, all within a few units: no scaling needed)."""
    embed = encoder(feat)
    return embed if proprio is None else torch.cat([embed, proprio.to(embed.dtype)], -1)
