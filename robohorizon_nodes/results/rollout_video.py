"""Rollout videos: an Episode's four views tiled 2 x 2 per step, with its reward and stage written over them.

    write_rollout_video(episode, "out/seed10000.mp4", num_stages=2)   # + out/seed10000.png (its last frame)
    frame = rollout_frame(episode, t=40, num_stages=2)                # (H', W', 3) uint8 RGB

OpenCV's VideoWriter with the ``mp4v`` codec (what the pip wheel can encode without ffmpeg's H.264). Views are
upscaled with nearest-neighbour (the 64 px frames stay sharp pixels); the text band above them says step, reward,
return so far, completed stages and success. The last frame is also saved as a PNG beside the MP4 to look at without
a player. Written to a temporary name and renamed into place.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

BAND_PX = 58           # text band above the tiled views


def tile_views(images: np.ndarray, names: tuple[str, ...], scale: int) -> np.ndarray:
    """(V, H, W, 3) uint8 -> (2H*scale, 2W*scale, 3), views in reading order, each labelled with its name."""
    v, h, w, _ = images.shape
    tiles = []
    for i in range(4):
        tile = np.zeros((h * scale, w * scale, 3), np.uint8)
        if i < v:
            tile = cv2.resize(images[i], (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
            cv2.putText(tile, names[i], (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    return np.concatenate([np.concatenate(tiles[:2], axis=1), np.concatenate(tiles[2:], axis=1)], axis=0)


def rollout_frame(episode, t: int, num_stages: int, scale: int = 3) -> np.ndarray:
    """Step ``t`` of ``episode`` as one RGB frame: views tiled, and step/reward/return/stage/success above them."""
    views = tile_views(episode.images[t], tuple(episode.view_names), scale)
    band = np.full((BAND_PX, views.shape[1], 3), 24, np.uint8)
    succeeded = bool(episode.success[: t + 1].any())
    lines = [f"{episode.task}  seed {episode.seed}  step {t}/{len(episode) - 1}",
             f"reward {float(episode.reward[t]):+.3f}  return {float(episode.reward[: t + 1].sum()):.2f}",
             f"stage {int(episode.stage[t])}/{num_stages}" + ("  SUCCESS" if succeeded else "")]
    for k, text in enumerate(lines):
        colour = (80, 255, 80) if k == 2 and succeeded else (235, 235, 235)
        cv2.putText(band, text, (6, 16 + 18 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    return np.concatenate([band, views], axis=0)


def write_rollout_video(episode, path: str | os.PathLike, num_stages: int, scale: int = 3,
                        fps: float | None = None) -> Path:
    """The whole episode as an MP4 at ``path`` (and its last frame as ``path`` with .png); ``fps`` defaults to the
    episode's control rate (``meta["control_hz"]``), i.e. real time."""
    fps = float(fps or episode.meta.get("control_hz") or 10.0)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = [rollout_frame(episode, t, num_stages, scale) for t in range(len(episode))]
    h, w = frames[0].shape[:2]
    tmp = path.with_name(path.stem + ".tmp.mp4")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV cannot write {tmp} with the mp4v codec")
    try:
        for frame in frames:
            writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)
    png_tmp = path.with_name(path.stem + ".tmp.png")
    cv2.imwrite(str(png_tmp), cv2.cvtColor(frames[-1], cv2.COLOR_RGB2BGR))
    os.replace(png_tmp, path.with_suffix(".png"))
    return path
