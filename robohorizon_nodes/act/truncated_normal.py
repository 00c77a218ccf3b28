"""Truncated normal on [low, high] per action dim (MV-MWM's actor distribution), with a reparameterised sample
so the actor's gradient can flow back through the world model's dynamics (paper §3.5)."""

from __future__ import annotations

import math

import torch

_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def _std_normal_cdf(x: torch.Tensor) -> torch.Tensor:
    return 0.5 * (1 + torch.erf(x / math.sqrt(2)))


class TruncatedNormal:
    """Independent truncated normals: loc, scale (..., A); log_prob and entropy sum over A."""

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor, low: float = -1.0, high: float = 1.0):
        self.loc, self.scale, self.low, self.high = loc, scale, low, high
        self.alpha = (low - loc) / scale
        self.beta = (high - loc) / scale
        self.cdf_alpha = _std_normal_cdf(self.alpha)
        self.mass = (_std_normal_cdf(self.beta) - self.cdf_alpha).clamp(min=1e-6)  # Z

    def rsample(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """Inverse-CDF sample, differentiable in loc and scale."""
        u = torch.rand(self.loc.shape, generator=generator, dtype=self.loc.dtype, device=self.loc.device)
        p = (self.cdf_alpha + u * self.mass) * 2 - 1
        x = self.loc + self.scale * math.sqrt(2) * torch.erfinv(p.clamp(-1 + 1e-6, 1 - 1e-6))
        return x.clamp(self.low, self.high)

    def mode(self) -> torch.Tensor:
        return self.loc.clamp(self.low, self.high)

    def log_prob(self, x: torch.Tensor, normalised: bool = True) -> torch.Tensor:
        """Log-density of x; ``normalised=False`` leaves out the truncation's normaliser -log Z, i.e. the log-density
        of the untruncated normal (what the BC baseline's loss uses)."""
        z = (x - self.loc) / self.scale
        logp = -0.5 * z.pow(2) - self.scale.log() - _LOG_SQRT_2PI
        return (logp - self.mass.log() if normalised else logp).sum(-1)

    def entropy(self) -> torch.Tensor:
        pdf = lambda x: torch.exp(-0.5 * x.pow(2) - _LOG_SQRT_2PI)  # noqa: E731
        ent = (_LOG_SQRT_2PI + 0.5 + self.scale.log() + self.mass.log()
               + (self.alpha * pdf(self.alpha) - self.beta * pdf(self.beta)) / (2 * self.mass))
        return ent.sum(-1)
