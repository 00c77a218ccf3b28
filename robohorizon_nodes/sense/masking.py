"""Which conv-feature tokens the encoder sees (paper §3.3, "View&Tube Masking").

A sample has T frames x V views x N tokens. Masks are boolean ``keep`` arrays of shape (B, T, V, N), True where
the encoder sees the token. Every strategy keeps the same number of tokens in every sample, so the kept tokens of a
batch stack into one (B, K, D) tensor without padding.

- ``view_tube`` (KMV-MAE): per sample, ``masked_views`` (3) of the 4 views are fully masked; the remaining view
  has ``floor(N * kept_view_mask_ratio)`` (95%) of its tokens masked, at the same positions in every frame of the
  key-horizon (tube masking, VideoMAE) so a token cannot be copied from a neighbouring frame.
- ``view_random`` (MV-MAE of MV-MWM, the ablation): the same ratios, but the visible view and its token positions
  are drawn afresh for every frame.
- ``single_view`` (MWM, the ablation): one view only (V = 1), ``single_view_mask_ratio`` (75%) of its tokens
  masked independently per frame.
"""

from __future__ import annotations

import math

import torch


def num_masked(tokens: int, ratio: float) -> int:
    """Tokens masked out of ``tokens`` at ``ratio``; floor, so at least one token stays visible when ratio < 1."""
    return min(int(math.floor(tokens * ratio + 1e-9)), tokens - 1)


class ViewTubeMasker:
    """Draws ``keep`` masks (B, T, V, N) bool. Deterministic given the ``torch.Generator`` passed in."""

    def __init__(self, strategy: str = "view_tube", masked_views: int = 3, kept_view_mask_ratio: float = 0.95,
                 single_view_mask_ratio: float = 0.75):
        if strategy not in ("view_tube", "view_random", "single_view"):
            raise ValueError(f"unknown masking strategy {strategy!r}")
        self.strategy = strategy
        self.masked_views = masked_views
        self.kept_view_mask_ratio = kept_view_mask_ratio
        self.single_view_mask_ratio = single_view_mask_ratio

    @classmethod
    def from_config(cls, cfg) -> "ViewTubeMasker":
        return cls(cfg.masking, cfg.masked_views, cfg.kept_view_mask_ratio, cfg.single_view_mask_ratio)

    def kept_per_sample(self, frames: int, views: int, tokens: int) -> int:
        if self.strategy == "single_view":
            return frames * views * (tokens - num_masked(tokens, self.single_view_mask_ratio))
        visible_views = views - self.masked_views
        return frames * visible_views * (tokens - num_masked(tokens, self.kept_view_mask_ratio))

    def __call__(self, batch: int, frames: int, views: int, tokens: int,
                 generator: torch.Generator | None = None) -> torch.Tensor:
        if self.strategy == "single_view":
            if views != 1:
                raise ValueError(f"single_view masking expects one view, got {views}")
            return _random_tokens((batch, frames, 1), tokens, num_masked(tokens, self.single_view_mask_ratio),
                                  generator)
        if self.masked_views >= views:
            raise ValueError(f"cannot mask {self.masked_views} of {views} views and keep one")
        hidden = num_masked(tokens, self.kept_view_mask_ratio)
        # Tube: one draw per sample broadcast over frames; random: one draw per (sample, frame).
        draw_frames = 1 if self.strategy == "view_tube" else frames
        view_order = torch.rand(batch, draw_frames, views, generator=generator).argsort(dim=-1)
        visible_view = view_order < (views - self.masked_views)  # (B, F, V) True for the visible view(s)
        token_keep = _random_tokens((batch, draw_frames, views), tokens, hidden, generator)  # (B, F, V, N)
        keep = visible_view[..., None] & token_keep
        return keep.expand(batch, frames, views, tokens).clone() if draw_frames == 1 else keep


def _random_tokens(lead: tuple[int, ...], tokens: int, hidden: int, generator) -> torch.Tensor:
    """(*lead, tokens) bool with exactly ``tokens - hidden`` True entries along the last axis, uniformly placed."""
    rank = torch.rand(*lead, tokens, generator=generator).argsort(dim=-1).argsort(dim=-1)
    return rank >= hidden


def control_setting(images: torch.Tensor, rewards: torch.Tensor | None, views: int, tokens: int):
    """Samples as the robot sees them at control time (``KMVMAE.encode_front``): every frame on its own (frame
    slot 0), the front view fully visible, the other views hidden.

    images (B, T, V, H, W, 3), rewards (B, T) or None -> images (B*T, 1, V, H, W, 3), rewards (B*T, 1) or None,
    keep (B*T, 1, V, N).
    """
    b, t = images.shape[:2]
    images = images.reshape(b * t, 1, *images.shape[2:])
    if rewards is not None:
        rewards = rewards.reshape(b * t, 1)
    return images, rewards, front_view_keep(b * t, 1, views, tokens)


def front_view_keep(batch: int, frames: int, views: int, tokens: int) -> torch.Tensor:
    """(B, T, V, N) keep mask of the control setting: every token of view 0 (front) visible, all other views hidden."""
    keep = torch.zeros(batch, frames, views, tokens, dtype=torch.bool)
    keep[:, :, 0] = True
    return keep


def front_tokens_keep(batch: int, frames: int, views: int, tokens: int, visible: int,
                      generator: torch.Generator | None = None) -> torch.Tensor:
    """(B, T, V, N) keep mask: ``visible`` random token positions of the front view (the same in every frame, a
    tube), all other views hidden. Between the training mask (1-2 tokens) and the control setting (all N)."""
    if not 1 <= visible <= tokens:
        raise ValueError(f"visible must be 1..{tokens}, got {visible}")
    keep = torch.zeros(batch, frames, views, tokens, dtype=torch.bool)
    keep[:, :, 0] = _random_tokens((batch, 1), tokens, tokens - visible, generator)
    return keep
