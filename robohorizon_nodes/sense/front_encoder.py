"""The frozen front-camera feature encoder as a NumPy callable (CONTRACT.md, "Feature encoder").

    encoder = FrontEncoder.from_spec("runs/mae")       # a KMV-MAE pretraining run dir (sense.pretrain)
    feat = encoder(images_uint8)                       # (n, H, W, 3) uint8 -> (n, tokens, D) float32
    encoder.sense_cfg                                  # the run's SenseConfig (keyframe thresholds, resolution)

``spec`` ``random:<seed>`` (TEST ONLY: the features carry no information, FINDINGS.md: 0% success) builds a randomly
initialised KMV-MAE of the ``cpu`` sense preset with ``torch.manual_seed(seed)``, so node tests and smoke runs need
no checkpoint; the same seed gives the same weights in every process.
"""

from __future__ import annotations

import numpy as np
import torch

from robohorizon_nodes.config import load_section
from robohorizon_nodes.sense.kmv_mae import KMVMAE

RANDOM_PREFIX = "random:"


class FrontEncoder:
    def __init__(self, model: KMVMAE, spec: str):
        self.model, self.spec = model.eval(), spec
        self.sense_cfg = model.cfg

    @classmethod
    def from_spec(cls, spec: str) -> "FrontEncoder":
        if spec.startswith(RANDOM_PREFIX):
            try:
                seed = int(spec[len(RANDOM_PREFIX):])
            except ValueError:
                raise ValueError(f"mae_run: expected random:<integer seed>, got {spec!r}") from None
            torch.manual_seed(seed)
            return cls(KMVMAE(load_section("sense", preset="cpu")), spec)
        if not spec:
            raise ValueError("mae_run: empty; give a KMV-MAE pretraining run directory (or random:<seed> in tests)")
        from robohorizon_nodes.sense.pretrain import load_pretrained  # noqa: PLC0415 (the trainer's imports)

        return cls(load_pretrained(spec), spec)

    @property
    def resolution(self) -> int:
        return int(self.sense_cfg.resolution)

    def __call__(self, images: np.ndarray) -> np.ndarray:
        """(n, H, W, 3) uint8 -> (n, tokens, D) float32."""
        with torch.inference_mode():
            return self.model.encode_front(torch.from_numpy(np.ascontiguousarray(images))).numpy()
