"""The frozen front-camera feature encoder as a NumPy callable (CONTRACT.md, "Feature encoder").

    encoder = FrontEncoder.from_spec("runs/mae")       # a representation run dir (sense.representation: KMV-MAE,
                                                       # TCN or a frozen pre-trained encoder)
    feat = encoder(images_uint8)                       # (n, H, W, 3) uint8 -> (n, tokens, D) float32
    encoder.sense_cfg                                  # the run's SenseConfig (keyframe thresholds, resolution)

    encoder = FrontEncoder.from_spec("runs/mae", views=("front", "wrist"))   # a policy that reads two cameras
    feat = encoder.encode_views([front, wrist])        # one (n, H, W, 3) per view -> (n, 2 * tokens, D)

The model's ``encode_front`` (``KMVMAE.encode_front`` for the paper's agent) without gradients, in chunks of ``batch`` frames. ``spec`` ``random:<seed>`` (TEST ONLY: the
features carry no information, FINDINGS.md: 0% success) builds a randomly initialised KMV-MAE of the ``cpu`` sense
preset with ``torch.manual_seed(seed)``, so node tests and smoke runs need no checkpoint; the same seed gives the
same weights in every process.

``views`` (``train.policy_views``) are the cameras a policy reads: each is encoded alone (``KMVMAE.encode_view``,
the other cameras masked, as ``encode_front`` masks them for the front), and their token rows are stacked in that
order, so ``feat_shape`` is (tokens x views, D) and the world model and actor see one longer token set. Only
representations with ``encode_view`` (KMV-MAE) read a camera other than the front.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.episode import VIEW_NAMES, check_view_names
from robohorizon_nodes.sense.kmv_mae import KMVMAE

RANDOM_PREFIX = "random:"


class FrontEncoder:
    def __init__(self, model: KMVMAE, spec: str = "", batch: int = 64, views=("front",)):
        self.model, self.spec, self.batch = model.eval(), spec, int(batch)
        self.sense_cfg = model.cfg
        self.views = check_view_names(views, "policy_views")
        if self.views != ("front",) and not hasattr(model, "encode_view"):
            raise ValueError(f"policy_views {list(self.views)}: the {type(model).__name__} representation "
                             f"({spec or 'this encoder'}) encodes the front camera only; use a KMV-MAE run")
        self.feat_shape = (int(model.tokens) * len(self.views), int(getattr(model, "width", model.cfg.width)))

    @classmethod
    def from_spec(cls, spec: str | os.PathLike, batch: int = 64, views=("front",)) -> "FrontEncoder":
        spec = str(spec)
        if spec.startswith(RANDOM_PREFIX):
            try:
                seed = int(spec[len(RANDOM_PREFIX):])
            except ValueError:
                raise ValueError(f"mae_run: expected random:<integer seed>, got {spec!r}") from None
            torch.manual_seed(seed)
            return cls(KMVMAE(load_section("sense", preset="cpu")), spec, batch, views)
        if not spec:
            raise ValueError("mae_run: empty; give a KMV-MAE pretraining run directory (or random:<seed> in tests)")
        from robohorizon_nodes.sense.representation import load_representation  # noqa: PLC0415

        return cls(load_representation(spec), spec, batch, views)

    @property
    def resolution(self) -> int:
        return int(self.sense_cfg.resolution)

    def __call__(self, images: np.ndarray) -> np.ndarray:
        """(n, H, W, 3) uint8 front images -> (n, tokens, D) float32; an encoder of several views refuses it (its
        features are :meth:`encode_views`')."""
        if self.views != ("front",):
            raise ValueError(f"this encoder reads {list(self.views)}: call encode_views with one image array each")
        return self.encode_views([images])

    def encode_views(self, images_by_view) -> np.ndarray:
        """One (n, H, W, 3) uint8 array per camera of ``views``, in that order -> (n, tokens x views, D) float32."""
        if len(images_by_view) != len(self.views):
            raise ValueError(f"encoder input: {len(images_by_view)} image arrays for the views {list(self.views)}")
        r = self.resolution
        arrays = [np.asarray(images) for images in images_by_view]
        for view, images in zip(self.views, arrays):
            if images.dtype != np.uint8 or images.ndim != 4 or images.shape[1:] != (r, r, 3):
                raise ValueError(f"encoder input ({view}): expected uint8 (N, {r}, {r}, 3), got {images.dtype} "
                                 f"{images.shape}")
            if len(images) != len(arrays[0]):
                raise ValueError(f"encoder input: {len(images)} {view} images against {len(arrays[0])} "
                                 f"{self.views[0]} ones")
        n, tokens = len(arrays[0]), self.feat_shape[0] // len(self.views)
        out = np.empty((n, *self.feat_shape), np.float32)
        with torch.inference_mode():
            for k, (view, images) in enumerate(zip(self.views, arrays)):
                for i in range(0, n, self.batch):
                    chunk = torch.from_numpy(np.ascontiguousarray(images[i:i + self.batch]))
                    # encode_front for the front: the only call every representation has
                    feat = (self.model.encode_front(chunk) if view == "front"
                            else self.model.encode_view(chunk, VIEW_NAMES.index(view)))
                    out[i:i + len(chunk), k * tokens:(k + 1) * tokens] = feat.float().numpy()
        return out
