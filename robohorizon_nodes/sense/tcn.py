"""A time-contrastive encoder (TCN, Sermanet et al. 2018, multi-view) for the TCN+WM baseline of Table 1.

    model = TimeContrastiveEncoder(cfg)                 # cfg: SenseConfig (resolution, stem_channels, width)
    tokens = model.encode_front(images_uint8)           # (B, H, W, 3) -> (B, N, D): FrontEncoder's interface
    loss = triplet_loss(model, anchor, positive, negative, margin=cfg.tcn_margin)   # (B, H, W, 3) uint8 each

Network: the KMV-MAE's conv stem (sense/conv_stem.py) to N = (H/16)^2 tokens of width D, a learned position
embedding, one MLP per token (small on purpose: a representation baseline, not a second MAE). The embedding the
loss sees is the L2-normalised mean of the tokens. Triplets (:func:`sample_triplets`): anchor = camera i at step
t, positive = another camera j at the same t (what is the same across views), negative = camera i at a step at
least ``tcn_negative_gap`` away (what changes over time), as multi-view TCN.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from robohorizon_nodes.sense.config import SenseConfig
from robohorizon_nodes.sense.conv_stem import ConvStem


class TimeContrastiveEncoder(nn.Module):
    def __init__(self, cfg: SenseConfig):
        super().__init__()
        self.cfg = cfg
        self.tokens = cfg.tokens_per_view
        self.stem = ConvStem(tuple(cfg.stem_channels), cfg.width)
        self.pos = nn.Parameter(torch.zeros(1, self.tokens, cfg.width))
        self.mlp = nn.Sequential(nn.LayerNorm(cfg.width), nn.Linear(cfg.width, cfg.width), nn.GELU(),
                                 nn.Linear(cfg.width, cfg.width))
        self.register_buffer("pixel_mean", torch.tensor(cfg.pixel_mean).view(3, 1, 1))
        self.register_buffer("pixel_std", torch.tensor(cfg.pixel_std).view(3, 1, 1))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) uint8 -> (B, N, D) tokens."""
        x = (images.to(torch.float32).div(255.0).movedim(-1, -3) - self.pixel_mean) / self.pixel_std
        tok = self.stem(x) + self.pos
        return tok + self.mlp(tok)

    def encode_front(self, images: torch.Tensor, grad: bool = False) -> torch.Tensor:
        """FrontEncoder's call: (B, H, W, 3) uint8 -> (B, N, D)."""
        with torch.set_grad_enabled(grad):
            return self(images)

    def embedding(self, images: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) uint8 -> (B, D), unit length: what the triplet loss compares."""
        return nn.functional.normalize(self(images).mean(1), dim=-1)


def triplet_loss(model: TimeContrastiveEncoder, anchor: torch.Tensor, positive: torch.Tensor,
                 negative: torch.Tensor, margin: float) -> torch.Tensor:
    """mean(max(0, |f(a) - f(p)|^2 - |f(a) - f(n)|^2 + margin)) over the batch (TCN's Eq. 1)."""
    a, p, n = model.embedding(anchor), model.embedding(positive), model.embedding(negative)
    return torch.relu((a - p).pow(2).sum(-1) - (a - n).pow(2).sum(-1) + margin).mean()


def sample_triplets(episodes: list[np.ndarray], count: int, negative_gap: int,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` (anchor, positive, negative) frames, each (count, H, W, 3) uint8, from episodes' images
    (T, V, H, W, 3) with T > negative_gap and V >= 2 (see the module docstring)."""
    usable = [ep for ep in episodes if ep.shape[0] > negative_gap and ep.shape[1] >= 2]
    if not usable:
        raise ValueError(f"tcn: no episode has more than tcn_negative_gap={negative_gap} steps and two views")
    out = []
    for _ in range(count):
        ep = usable[int(rng.integers(len(usable)))]
        t_len, views = ep.shape[:2]
        t = int(rng.integers(t_len))
        i, j = (int(v) for v in rng.choice(views, size=2, replace=False))
        far = np.flatnonzero(np.abs(np.arange(t_len) - t) >= negative_gap)
        out.append((ep[t, i], ep[t, j], ep[int(rng.choice(far)), i]))
    anchor, positive, negative = (np.stack(x) for x in zip(*out))
    return anchor, positive, negative
