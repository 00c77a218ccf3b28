"""Image augmentation of the front view for cached features: random shift (DrQ) + brightness/contrast jitter.

The replay encodes a few augmented copies of every frame once, when an episode enters, and samples among them
(FINDINGS.md: behaviour cloning on frozen features went from 5-25% to 40-65% success with crop copies).
Each frame of each copy gets its own shift and jitter (DrQ augments every image independently).
"""

from __future__ import annotations

import numpy as np


def shifted_jittered_copies(frames: np.ndarray, copies: int, pad_px: int, brightness_delta: float,
                            contrast_range: float, rng: np.random.Generator) -> np.ndarray:
    """``copies`` augmented versions of ``frames``.

    frames (T, H, W, 3) uint8 -> (copies, T, H, W, 3) uint8. Shift: replicate-pad ``pad_px`` on every side and
    crop an H x W window at a uniform offset in [0, 2 * pad_px] (DrQ). Jitter: x' = (x - mean(x)) * c + mean(x) + b
    with c ~ U[1 - contrast_range, 1 + contrast_range] and b ~ U[-brightness_delta, brightness_delta] on the 0..1
    scale, per image, then rounded and clipped back to uint8.
    """
    t, h, w, _ = frames.shape
    out = np.empty((copies, t, h, w, 3), np.uint8)
    if copies == 0:
        return out
    padded = np.pad(frames, ((0, 0), (pad_px, pad_px), (pad_px, pad_px), (0, 0)), mode="edge")
    offsets = rng.integers(0, 2 * pad_px + 1, size=(copies, t, 2))
    contrast = rng.uniform(1.0 - contrast_range, 1.0 + contrast_range, size=(copies, t))
    brightness = rng.uniform(-brightness_delta, brightness_delta, size=(copies, t)) * 255.0
    for c in range(copies):
        for i in range(t):
            dy, dx = offsets[c, i]
            out[c, i] = padded[i, dy:dy + h, dx:dx + w]
    crops = out.astype(np.float32)
    mean = crops.mean(axis=(2, 3, 4), keepdims=True)
    crops = (crops - mean) * contrast[:, :, None, None, None] + mean + brightness[:, :, None, None, None]
    np.rint(crops, out=crops)
    np.clip(crops, 0, 255, out=crops)
    out[:] = crops
    return out
