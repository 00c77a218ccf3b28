"""The frozen front-camera encoder as a numpy -> numpy callable (CONTRACT.md "Feature encoder").

    encoder = FrontEncoder.from_run("runs/pob/kmv_mae")
    feats = encoder(images)          # (N, H, W, 3) uint8 -> (N, tokens, D) float32, in chunks of ``batch``
"""

from __future__ import annotations

import os

import numpy as np
import torch


class FrontEncoder:
    """``KMVMAE.encode_front`` without gradients, taking and returning numpy arrays."""

    def __init__(self, model, batch: int = 64):
        self.model = model.eval()
        self.batch = int(batch)
        self.resolution = int(model.cfg.resolution)
        self.feat_shape = (int(model.tokens), int(model.cfg.width))

    @classmethod
    def from_run(cls, run_dir: str | os.PathLike, batch: int = 64) -> "FrontEncoder":
        from robohorizon_nodes.sense.pretrain import load_pretrained  # noqa: PLC0415

        return cls(load_pretrained(run_dir), batch)

    def __call__(self, images: np.ndarray) -> np.ndarray:
        images = np.asarray(images)
        if images.dtype != np.uint8 or images.ndim != 4 or images.shape[1:] != (self.resolution,
                                                                                 self.resolution, 3):
            raise ValueError(f"encoder input: expected uint8 (N, {self.resolution}, {self.resolution}, 3), "
                             f"got {images.dtype} {images.shape}")
        out = np.empty((len(images), *self.feat_shape), np.float32)
        with torch.inference_mode():
            for i in range(0, len(images), self.batch):
                chunk = torch.from_numpy(np.ascontiguousarray(images[i:i + self.batch]))
                out[i:i + len(chunk)] = self.model.encode_front(chunk).float().numpy()
        return out
