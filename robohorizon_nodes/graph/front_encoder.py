"""The frozen front-camera encoder a graph node runs, named by one string (CONTRACT.md "Feature encoder"):

    encoder = front_encoder("runs/pob/kmv_mae", resolution=64)   # a pretraining run: load_pretrained(...)
    encoder = front_encoder("random:3", resolution=32)           # tests only: an untrained KMV-MAE, torch seed 3
    feats = encoder(images)                                      # (n, H, W, 3) uint8 -> (n, N, D) float32

``random:<seed>`` builds the `sense` cpu preset's KMV-MAE at ``resolution`` from ``torch.manual_seed(seed)``: the
same seed gives bit-identical features in every process, so an actor and a replay node agree without a run
directory. A pretraining run's own resolution must equal ``resolution`` (the driver's images).
"""

from __future__ import annotations

import torch

from robohorizon_nodes.config import load_section
from robohorizon_nodes.train.features import FrontEncoder

RANDOM_PREFIX = "random:"


def front_encoder(spec: str, resolution: int) -> FrontEncoder:
    if not spec:
        raise ValueError("encoder: empty; give a pretraining run directory or random:<seed> (tests)")
    if spec.startswith(RANDOM_PREFIX):
        import robohorizon_nodes.sense.config  # noqa: F401,PLC0415  (registers the `sense` section)
        from robohorizon_nodes.sense.kmv_mae import KMVMAE  # noqa: PLC0415

        try:
            seed = int(spec[len(RANDOM_PREFIX):])
        except ValueError:
            raise ValueError(f"encoder: {spec!r} is not random:<integer seed>") from None
        cfg = load_section("sense", preset="cpu", overrides={"resolution": int(resolution)})
        state = torch.get_rng_state()
        torch.manual_seed(seed)
        try:
            model = KMVMAE(cfg)
        finally:
            torch.set_rng_state(state)  # do not disturb the caller's RNG stream
        return FrontEncoder(model)
    encoder = FrontEncoder.from_run(spec)
    if encoder.resolution != int(resolution):
        raise ValueError(f"encoder: run {spec} was pretrained at {encoder.resolution} px, images are {resolution} px")
    return encoder
