"""Image augmentation of the front view for cached features: random shift (DrQ) + brightness/contrast jitter.

The replay encodes a few augmented copies of every frame once, when an episode enters, and samples among them
(FINDINGS.md: behaviour cloning on frozen features went from 5-25% to 40-65% success with crop copies).
Each frame of each copy gets its own shift and jitter (DrQ augments every image independently).

    params = draw_shift_jitter(copies, t, pad_px, brightness_delta, contrast_range, rng)
    out = apply_shift_jitter(frames, params.shift[c], params.contrast[c], params.brightness[c])   # copy c
    copies = shifted_jittered_copies(frames, copies, pad_px, brightness_delta, contrast_range, rng)  # both at once

The parameters are drawn apart from the pixels so they can be looked at, kept or sent on their own. A frames batch
(agent.mae_online) still carries the augmented front view as an image beside the stored views: rebuilding it from
the parameters would move this work onto the learner's thread, where it costs more than the bytes it saves take to
travel (benchmarks/frames_batch.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class ShiftJitter:
    """Per-image augmentation parameters of ``copies`` copies of a ``t``-frame clip."""
    shift: np.ndarray       # (copies, t, 2) int (dy, dx): the crop window's offset from the centre, in [-pad, pad]
    contrast: np.ndarray    # (copies, t) the factor c
    brightness: np.ndarray  # (copies, t) the offset b on the 0..255 scale


def draw_shift_jitter(copies: int, t: int, pad_px: int, brightness_delta: float, contrast_range: float,
                      rng: np.random.Generator) -> ShiftJitter:
    """Offsets uniform in [-pad_px, pad_px] on each axis, c ~ U[1 - contrast_range, 1 + contrast_range], b ~
    U[-brightness_delta, brightness_delta] on the 0..1 scale (stored x 255), drawn in that order."""
    offsets = rng.integers(0, 2 * pad_px + 1, size=(copies, t, 2))
    contrast = rng.uniform(1.0 - contrast_range, 1.0 + contrast_range, size=(copies, t))
    brightness = rng.uniform(-brightness_delta, brightness_delta, size=(copies, t)) * 255.0
    return ShiftJitter(offsets - pad_px, contrast, brightness)


def apply_shift_jitter(frames: np.ndarray, shift: np.ndarray, contrast: np.ndarray,
                       brightness: np.ndarray) -> np.ndarray:
    """frames (T, H, W, 3) uint8 -> (T, H, W, 3) uint8. Shift: an H x W window of the frame replicate-padded on
    every side, ``shift`` away from the centre (DrQ). Jitter: x' = (x - mean(x)) * c + mean(x) + b per image, then
    rounded and clipped back to uint8. A frame whose parameters are the identity (shift 0, c 1, b 0) is copied
    as it is."""
    t, h, w, _ = frames.shape
    shift = np.asarray(shift).reshape(t, 2)
    contrast, brightness = np.asarray(contrast).reshape(t), np.asarray(brightness).reshape(t)
    out = np.array(frames, np.uint8, copy=True)
    moved = np.flatnonzero((shift != 0).any(axis=1) | (contrast != 1) | (brightness != 0))
    if not len(moved):
        return out
    pad = int(np.abs(shift[moved]).max())
    padded = np.pad(frames[moved], ((0, 0), (pad, pad), (pad, pad), (0, 0)), mode="edge")
    for j, i in enumerate(moved):
        dy, dx = shift[i] + pad
        out[i] = padded[j, dy:dy + h, dx:dx + w]
    crops = out[moved].astype(np.float32)
    mean = crops.mean(axis=(1, 2, 3), keepdims=True)
    crops = (crops - mean) * contrast[moved, None, None, None] + mean + brightness[moved, None, None, None]
    np.rint(crops, out=crops)
    np.clip(crops, 0, 255, out=crops)
    out[moved] = crops
    return out


def shifted_jittered_copies(frames: np.ndarray, copies: int, pad_px: int, brightness_delta: float,
                            contrast_range: float, rng: np.random.Generator) -> np.ndarray:
    """``copies`` augmented versions of ``frames``: (T, H, W, 3) uint8 -> (copies, T, H, W, 3) uint8, each image
    with its own parameters from :func:`draw_shift_jitter`, applied by :func:`apply_shift_jitter`."""
    t, h, w, _ = frames.shape
    out = np.empty((copies, t, h, w, 3), np.uint8)
    params = draw_shift_jitter(copies, t, pad_px, brightness_delta, contrast_range, rng)
    for c in range(copies):
        out[c] = apply_shift_jitter(frames, params.shift[c], params.contrast[c], params.brightness[c])
    return out

