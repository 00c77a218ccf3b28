"""The frozen front-camera feature encoder as a NumPy callable (CONTRACT.md, "Feature encoder").

    encoder = FrontEncoder.from_spec("runs/mae")       # a representation run dir (sense.representation: KMV-MAE,
                                                       # TCN or a frozen pre-trained encoder)
    feat = encoder(images_uint8)                       # (n, H, W, 3) uint8 -> (n, tokens, D) float32
    encoder.sense_cfg                                  # the run's SenseConfig (keyframe thresholds, resolution)

The model's ``encode_front`` (``KMVMAE.encode_front`` for the paper's agent) without gradients, in chunks of ``batch`` frames. ``spec`` ``random:<seed>`` (TEST ONLY: the
features carry no information, FINDINGS.md: 0% success) builds a randomly initialised KMV-MAE of the ``cpu`` sense
preset with ``torch.manual_seed(seed)``, so node tests and smoke runs need no checkpoint; the same seed gives the
same weights in every process.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from robohorizon_nodes.config import load_section
from robohorizon_nodes.sense.kmv_mae import KMVMAE

RANDOM_PREFIX = "random:"


class FrontEncoder:
    def __init__(self, model: KMVMAE, spec: str = "", batch: int = 64):
        self.model, self.spec, self.batch = model.eval(), spec, int(batch)
        self.sense_cfg = model.cfg
        self.feat_shape = (int(model.tokens), int(getattr(model, "width", model.cfg.width)))

    @classmethod
    def from_spec(cls, spec: str | os.PathLike, batch: int = 64) -> "FrontEncoder":
        spec = str(spec)
        if spec.startswith(RANDOM_PREFIX):
            try:
                seed = int(spec[len(RANDOM_PREFIX):])
            except ValueError:
                raise ValueError(f"mae_run: expected random:<integer seed>, got {spec!r}") from None
            torch.manual_seed(seed)
            return cls(KMVMAE(load_section("sense", preset="cpu")), spec, batch)
        if not spec:
            raise ValueError("mae_run: empty; give a KMV-MAE pretraining run directory (or random:<seed> in tests)")
        from robohorizon_nodes.sense.representation import load_representation  # noqa: PLC0415

        return cls(load_representation(spec), spec, batch)

    @property
    def resolution(self) -> int:
        return int(self.sense_cfg.resolution)

    def __call__(self, images: np.ndarray) -> np.ndarray:
        """(n, H, W, 3) uint8 -> (n, tokens, D) float32."""
        images = np.asarray(images)
        r = self.resolution
        if images.dtype != np.uint8 or images.ndim != 4 or images.shape[1:] != (r, r, 3):
            raise ValueError(f"encoder input: expected uint8 (N, {r}, {r}, 3), got {images.dtype} {images.shape}")
        out = np.empty((len(images), *self.feat_shape), np.float32)
        with torch.inference_mode():
            for i in range(0, len(images), self.batch):
                chunk = torch.from_numpy(np.ascontiguousarray(images[i:i + self.batch]))
                out[i:i + len(chunk)] = self.model.encode_front(chunk).float().numpy()
        return out
