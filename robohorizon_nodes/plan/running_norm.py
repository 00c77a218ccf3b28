"""Per-dimension standardisation by running moments, as a module whose buffers travel with exported weights."""

from __future__ import annotations

import torch
from torch import nn


class RunningNorm(nn.Module):
    """Per-dimension standardisation by the running mean and variance of every vector it was updated with
    (Chan et al.'s parallel merge of batch moments), held in buffers so the exported weights carry them."""

    def __init__(self, dim: int, eps: float = 1e-3):
        super().__init__()
        self.eps = eps
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(dim, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, self.mean.shape[0]).double()
        n = x.shape[0]
        if n == 0:
            return
        b_mean = x.mean(0)
        b_m2 = ((x - b_mean) ** 2).sum(0)
        total = self.count + n
        delta = b_mean - self.mean
        self.mean += delta * n / total
        self.m2 += b_m2 + delta ** 2 * self.count * n / total
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.count < 2:
            return x
        std = torch.sqrt(self.m2 / (self.count - 1)).float() + self.eps
        return (x - self.mean.float()) / std
