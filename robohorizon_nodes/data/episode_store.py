"""The on-disk episode store: one directory, readable with numpy alone.

Layout (format version 1)::

    DIR/meta/info.json        format version, field dtypes and shapes, view names, resolution, episode count
    DIR/meta/episodes.jsonl   one JSON line per episode: index, file, task, seed, length, success, description,
                              state_names, view_names, meta (``meta["reward_labels"]``: which reward program
                              wrote the episode's ``reward`` / ``stage``, see :meth:`EpisodeStore.write_reward_labels`)
    DIR/episodes/episode_000000.npz   one uncompressed ``.npz`` per episode (the chunk), arrays as in
                              :mod:`robohorizon_nodes.data.episode` (images uint8 (T, V, H, W, 3), ...)

Every file is written to a temporary name and renamed into place, and an episode is listed in
``episodes.jsonl`` only after its ``.npz`` is complete, so a crash never leaves a listed, half-written
episode. Relabelling rewrites an episode's ``.npz`` and then the whole index, each atomically. Reading another tool's data: ``np.load("DIR/episodes/episode_000000.npz")``.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from robohorizon_nodes.data.atomic import atomic_write
from robohorizon_nodes.data.episode import _ARRAY_FIELDS, REWARD_LABELS_KEY, Episode

FORMAT_VERSION = 1


class EpisodeStoreError(RuntimeError):
    pass


class EpisodeStore:
    """Append-only store of :class:`Episode` objects under ``root``."""

    def __init__(self, root: str | os.PathLike, create: bool = True):
        self.root = Path(root)
        self.meta_dir = self.root / "meta"
        self.episode_dir = self.root / "episodes"
        if create:
            self.meta_dir.mkdir(parents=True, exist_ok=True)
            self.episode_dir.mkdir(parents=True, exist_ok=True)
        elif not (self.meta_dir / "info.json").is_file():
            raise EpisodeStoreError(f"{self.root} is not an episode store (no meta/info.json)")
        self._index = self._read_index()

    # ---- reading -------------------------------------------------------------------------------------------
    def _read_index(self) -> list[dict]:
        path = self.meta_dir / "episodes.jsonl"
        if not path.is_file():
            return []
        rows = []
        with path.open() as f:
            for line_no, line in enumerate(f, 1):
                line = line.strip()
                if not line:
                    continue
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError:
                    # A torn last line from a crash: everything before it is intact.
                    break
        return rows

    def __len__(self) -> int:
        return len(self._index)

    @property
    def index(self) -> list[dict]:
        return list(self._index)

    def info(self) -> dict:
        path = self.meta_dir / "info.json"
        return json.loads(path.read_text()) if path.is_file() else {}

    def load(self, i: int, with_images: bool = True) -> Episode:
        """Episode ``i``. ``with_images=False`` skips reading the pixels (the bulk of the file) and returns
        ``images`` of shape (T, V, 0, 0, 3), for code that needs only proprioception, actions and task state."""
        if not 0 <= i < len(self._index):
            raise IndexError(f"episode {i} not in store {self.root} ({len(self._index)} episodes)")
        row = self._index[i]
        views = tuple(row.get("view_names") or self.info().get("view_names", ()))
        with np.load(self.episode_dir / row["file"], allow_pickle=False) as z:
            arrays = {name: z[name] for name in _ARRAY_FIELDS if with_images or name != "images"}
        if not with_images:
            arrays["images"] = np.zeros((len(arrays["state"]), len(views), 0, 0, 3), np.uint8)
        return Episode(task=row["task"], seed=int(row["seed"]), state_names=tuple(row["state_names"]),
                       view_names=views, description=row.get("description", ""), meta=row.get("meta", {}),
                       **arrays)

    def __iter__(self) -> Iterator[Episode]:
        for i in range(len(self)):
            yield self.load(i)

    def indices_of(self, task: str) -> list[int]:
        """Store indices of ``task``'s episodes, in the order they were appended."""
        return [int(row["index"]) for row in self._index if row["task"] == task]

    def episodes_of(self, task: str, limit: int | None = None, with_images: bool = True) -> list[Episode]:
        """The first ``limit`` (default all) episodes of ``task``, in append order; ``[]`` if there are none."""
        return [self.load(i, with_images) for i in self.indices_of(task)[:limit]]

    def tasks(self) -> list[str]:
        """Tasks with at least one episode, sorted."""
        return sorted({row["task"] for row in self._index})

    # ---- writing -------------------------------------------------------------------------------------------
    def append(self, episode: Episode) -> int:
        """Write ``episode`` and return its index."""
        episode.validate()
        info = self.info()
        if info and info.get("resolution") not in (None, episode.resolution):
            raise EpisodeStoreError(
                f"episode resolution {episode.resolution} differs from store resolution {info['resolution']}")
        i = len(self._index)
        name = f"episode_{i:06d}.npz"
        atomic_write(self.episode_dir / name, lambda f: np.savez(f, **episode.arrays()))
        row = {
            "index": i, "file": name, "task": episode.task, "seed": episode.seed, "length": len(episode),
            "success": episode.succeeded, "description": episode.description,
            "state_names": list(episode.state_names), "view_names": list(episode.view_names),
            "meta": episode.meta,
        }
        with open(self.meta_dir / "episodes.jsonl", "a") as f:
            f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self._index.append(row)
        self._write_info(episode)
        return i

    def write_reward_labels(self, i: int, reward: np.ndarray, stage: np.ndarray,
                            provenance: Mapping[str, Any]) -> None:
        """Replace episode ``i``'s ``reward`` (T,) float32 and ``stage`` (T,) int16 with a reward program's labels and
        record ``provenance`` (e.g. program sha256, backend) as ``meta["reward_labels"]``, with the simulator's own
        stages (before any labelling) kept there as ``sim_stage`` (a list of ints)."""
        episode = self.load(i)
        prior = episode.reward_labels
        sim_stage = prior["sim_stage"] if prior and "sim_stage" in prior else episode.stage.tolist()
        labelled = dataclasses.replace(
            episode, reward=np.asarray(reward, np.float32), stage=np.asarray(stage, np.int16),
            meta={**episode.meta, REWARD_LABELS_KEY: {**provenance, "sim_stage": sim_stage}})  # validates lengths and dtypes
        row = self._index[i]
        atomic_write(self.episode_dir / row["file"], lambda f: np.savez(f, **labelled.arrays()))
        self._index[i] = {**row, "meta": labelled.meta}
        payload = "".join(json.dumps(r) + "\n" for r in self._index).encode()
        atomic_write(self.meta_dir / "episodes.jsonl", lambda f: f.write(payload))

    def _write_info(self, episode: Episode) -> None:
        fields = {name: {"dtype": str(arr.dtype), "shape_per_step": list(arr.shape[1:])}
                  for name, arr in episode.arrays().items()}
        info = {
            "format_version": FORMAT_VERSION,
            "num_episodes": len(self._index),
            "num_steps": int(sum(r["length"] for r in self._index)),
            "tasks": sorted({r["task"] for r in self._index}),
            "resolution": episode.resolution,
            "view_names": list(episode.view_names),
            "fields": fields,
        }
        payload = json.dumps(info, indent=2).encode()
        atomic_write(self.meta_dir / "info.json", lambda f: f.write(payload))
