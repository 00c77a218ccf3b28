"""A frozen pre-trained image encoder from a local file, for the CLIP+WM and MAE+WM baselines of Table 1.

    model = load_pretrained_encoder(cfg)        # cfg.pretrained_checkpoint: a TorchScript file on this machine
    tokens = model.encode_front(images_uint8)   # (B, H, W, 3) -> (B, N, D): FrontEncoder's interface

CLIP and ImageNet-MAE weights cannot be downloaded here (no network, no weights on disk), so nothing is fetched:
the file must be a TorchScript module exported elsewhere (``torch.jit.save(torch.jit.script(m), PATH)``) that takes
(B, H, W, 3) uint8 frames at the run's ``resolution`` and returns (B, N, D) float tokens -- its own resizing and
normalisation baked in (e.g. CLIP's 224 px and mean/std; its patch tokens, or the CLS token as N = 1). Without a
checkpoint the run refuses with :data:`NEEDS_WEIGHTS`, and a results table says so instead of printing a number.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from robohorizon_nodes.sense.config import SenseConfig

NEEDS_WEIGHTS = ("needs local pretrained weights: set sense.pretrained_checkpoint to a TorchScript export of the "
                 "{name} image encoder (--agent-set sense.pretrained_checkpoint=PATH); they cannot be downloaded on "
                 "this machine")


class PretrainedFrontEncoder(nn.Module):
    """Wraps the TorchScript module; ``cfg``, ``tokens`` and ``encode_front`` as KMV-MAE has them."""

    def __init__(self, cfg: SenseConfig, module: torch.jit.ScriptModule):
        super().__init__()
        self.cfg, self.module = cfg, module
        r = cfg.resolution
        with torch.inference_mode():
            probe = module(torch.zeros(1, r, r, 3, dtype=torch.uint8))
        if probe.ndim != 3 or probe.shape[0] != 1:
            raise ValueError(f"{cfg.pretrained_checkpoint}: expected (B, N, D) tokens from (B, {r}, {r}, 3) uint8, "
                             f"got shape {tuple(probe.shape)}")
        self.tokens, self.width = int(probe.shape[1]), int(probe.shape[2])

    def encode_front(self, images: torch.Tensor, grad: bool = False) -> torch.Tensor:
        if grad:
            raise ValueError("the pre-trained encoder is frozen (CLIP+WM / MAE+WM use frozen representations)")
        with torch.no_grad():
            return self.module(images).float()


def load_pretrained_encoder(cfg: SenseConfig) -> PretrainedFrontEncoder:
    """ValueError naming the field when no checkpoint is given or the file is missing."""
    path = cfg.pretrained_checkpoint
    if not path:
        raise ValueError(f"representation pretrained ({cfg.pretrained_name}): "
                         + NEEDS_WEIGHTS.format(name=cfg.pretrained_name))
    if not Path(path).is_file():
        raise ValueError(f"sense.pretrained_checkpoint {path}: no such file ({cfg.pretrained_name} encoder)")
    return PretrainedFrontEncoder(cfg, torch.jit.load(str(path), map_location="cpu")).eval()
