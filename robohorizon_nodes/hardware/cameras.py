"""Compose the contract's four square views from any four camera streams (ROS-free).

Each stream delivers frames as raw bytes + ``encoding`` (as a ``sensor_msgs/Image`` carries them); a frame is
converted to RGB, centre-cropped to a square and area-resampled to the contract resolution. The sync policy:
at a step's reference time, every view's LATEST frame must be stamped within ``tolerance_s`` of it (either
side: a frame from the future means the camera clock is off). A missing or stale view raises
:class:`CameraFrameError` with the reason; the driver rejects that step (contract: never drop silently).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from robohorizon_nodes.data.episode import VIEW_NAMES

# encoding -> (channels, channel indices giving R, G, B); uint8 encodings only (the contract's rgb8)
_ENCODINGS = {"rgb8": (3, (0, 1, 2)), "bgr8": (3, (2, 1, 0)), "rgba8": (4, (0, 1, 2)), "bgra8": (4, (2, 1, 0)),
              "mono8": (1, (0, 0, 0))}


class CameraFrameError(ValueError):
    """A view is missing, stale, or not decodable; the message is the one-line reason."""


def frame_to_rgb(data: bytes, height: int, width: int, encoding: str, step: int, view: str = "image") -> np.ndarray:
    """(height, width, 3) uint8 from an Image's fields; CameraFrameError naming ``view`` for anything else."""
    if encoding not in _ENCODINGS:
        raise CameraFrameError(f"{view}: encoding {encoding!r} not supported; use one of {sorted(_ENCODINGS)}")
    channels, order = _ENCODINGS[encoding]
    if height < 1 or width < 1 or step < width * channels:
        raise CameraFrameError(f"{view}: bad geometry {height}x{width}, step {step} for {encoding}")
    if len(data) < step * height:
        raise CameraFrameError(f"{view}: {len(data)} bytes, expected {step * height} ({height} rows x step {step})")
    rows = np.frombuffer(bytes(data), dtype=np.uint8, count=step * height).reshape(height, step)
    pixels = rows[:, :width * channels].reshape(height, width, channels)
    return np.ascontiguousarray(pixels[:, :, list(order)])


@functools.lru_cache(maxsize=32)
def _area_matrix(n_in: int, n_out: int) -> np.ndarray:
    """(n_out, n_in) weights: output pixel i averages input interval [i, i+1) * n_in / n_out by overlap."""
    edges = np.arange(n_out + 1) * (n_in / n_out)
    lo, hi = edges[:-1, None], edges[1:, None]
    left, right = np.arange(n_in)[None], np.arange(1, n_in + 1)[None]
    overlap = np.clip(np.minimum(hi, right) - np.maximum(lo, left), 0.0, None)
    return overlap / overlap.sum(axis=1, keepdims=True)


def square_resize(image: np.ndarray, resolution: int) -> np.ndarray:
    """Centre-crop (H, W, 3) uint8 to a square and area-resample it to (resolution, resolution, 3) uint8."""
    h, w = image.shape[:2]
    side = min(h, w)
    top, left = (h - side) // 2, (w - side) // 2
    crop = image[top:top + side, left:left + side].astype(np.float64)
    if side == resolution:
        return image[top:top + side, left:left + side].copy()
    m = _area_matrix(side, resolution)
    out = np.einsum("ij,jkc,lk->ilc", m, crop, m)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


@dataclasses.dataclass
class Frame:
    rgb: np.ndarray       # (H, W, 3) uint8 as received (converted to RGB)
    stamp_ns: int         # capture time from the camera's header


class CameraComposer:
    """Latest frame per view; :meth:`compose` checks the sync policy and returns the four contract images."""

    def __init__(self, topics: dict[str, str], resolution: int, tolerance_s: float):
        missing = [v for v in VIEW_NAMES if v not in topics]
        if missing:
            raise ValueError(f"camera topics: no topic for view(s) {missing}")
        self.topics = dict(topics)
        self.resolution = int(resolution)
        self.tolerance_ns = int(tolerance_s * 1e9)
        self.latest: dict[str, Frame] = {}

    def add(self, view: str, rgb: np.ndarray, stamp_ns: int) -> None:
        if view not in self.topics:
            raise ValueError(f"unknown view {view!r}; views: {list(VIEW_NAMES)}")
        self.latest[view] = Frame(rgb, int(stamp_ns))

    def problem(self, reference_ns: int) -> str | None:
        """None if every view has a frame within the tolerance of ``reference_ns``, else the first reason."""
        for view in VIEW_NAMES:
            frame = self.latest.get(view)
            if frame is None:
                return f"no frame yet from camera {view} (topic {self.topics[view]})"
            age_s = (reference_ns - frame.stamp_ns) / 1e9
            if abs(age_s) * 1e9 > self.tolerance_ns:
                when = f"{age_s:.3f} s old" if age_s > 0 else f"stamped {-age_s:.3f} s in the future"
                return (f"stale frame from camera {view} (topic {self.topics[view]}): {when}, tolerance "
                        f"{self.tolerance_ns / 1e9:.3f} s")
        return None

    def compose(self, reference_ns: int) -> dict[str, np.ndarray]:
        """The four views at the contract resolution, or CameraFrameError with the reason."""
        reason = self.problem(reference_ns)
        if reason:
            raise CameraFrameError(reason)
        return {view: square_resize(self.latest[view].rgb, self.resolution) for view in VIEW_NAMES}
