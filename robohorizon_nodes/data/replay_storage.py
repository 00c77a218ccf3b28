"""The replay's on-disk format: append-only chunk files plus one manifest replaced by atomic rename.

Layout (format version 1)::

    ROOT/manifest.json              the truth: layout (what the stored features depend on), feature shape,
                                    next entry id, ``online_steps_inserted`` (online steps ever committed: only
                                    grows, eviction does not lower it), ``committed_seeds`` (per pool, the start
                                    seeds of every episode ever committed, as sorted inclusive [first, last]
                                    ranges: eviction does not remove them, so an evaluation can refuse every seed
                                    the learner may have trained on), and one record per stored episode (id, key,
                                    pool, task, seed, length, keyframes, content_sha256, and name + sha256 + bytes
                                    of its files)
    ROOT/chunks/00000007.feat.npy   (C, T, N, D) float16 encoder features, copy 0 = clean frame, 1.. = augmented
    ROOT/chunks/00000007.frames.npy (T, V, H, W, 3) uint8 stored views (``layout["stored_views"]`` order)
    ROOT/chunks/00000007.steps.npz  per-step arrays (T,): action (T, 4) sim units, reward, success, horizon_id,
                                    steps_to_horizon_end, joint_vel/gripper_open (the keyframe inputs)

Every file of an entry is written to a temporary name, fsynced and renamed into place, the folder fsynced, and only
then is the manifest replaced (temp + fsync + ``os.replace`` + folder fsync). So a crash at any point leaves the
previous manifest or the new one, never a half-written listed chunk; a chunk file no manifest lists (a torn insert,
or an evicted entry whose files were not yet removed) is deleted on the next open. One process owns a root.
Manifest cost: it is rewritten whole on every insert (~650 bytes per entry: 2e6 steps of 200-step episodes =
10,000 entries = ~6.5 MB a write), fine at one insert per episode.

Chunked inserts (the replay_node): a chunk of an unfinished episode, keyed (actor_id, episode_id,
chunk_index), is written to ``ROOT/staging/<sha256 of the key>.npz`` (temp + fsync + rename + folder fsync) and only
then acknowledged; the file holds the chunk's Episode arrays plus a ``header`` (JSON as uint8: key, episode key,
chunk_sha256, last_chunk, demo, task, seed, names, description, meta). A staging file exists complete or not at
all, so it needs no manifest record (no manifest rewrite per chunk). When an episode's chunks are all there, the
assembled episode's entry goes in with the one manifest replace of :meth:`ReplayStorage.append` (its record lists
``chunk_sha256``, so a late retry of any of its chunks is recognised); the staged files are removed after that. On
open, temp files (a torn write) and staged files whose episode the manifest already lists are removed; the rest
survive.

Stale staged chunks (an episode that can never complete: data/replay_chunks.py decides which): :meth:`drop_staged`
first replaces the manifest with the episode key added to ``dropped_staged`` (the newest ``DROPPED_KEYS_KEPT``
keys, each with the reason) and the counters ``staged_chunks_dropped`` / ``staged_episodes_dropped`` raised, then
removes the files; a crash in between is finished on the next open (staged files of a listed dropped key are
removed), so a drop, once decided, is durable and counted once.

Read-only (``read_only=True``: a Replay opened without an encoder, for evaluation or inspection): the root must
hold a manifest; nothing is created, removed or written (no ``staging/``, no clean-up of torn files, which are
ignored), every writing method raises :class:`ReplayStorageError`. Works on a read-only copy of a replay.

Test-only: ``ROBOHORIZON_TEST_PAUSE_AT=stage`` or ``=manifest`` (optionally ``:N``, skip the first N times) makes
the process print one line to stderr and sleep forever with a staged chunk's temp file fsynced but not renamed
(``stage``), or with a new entry's files durable and the new manifest's temp file fsynced but not renamed
(``manifest``), so a crash test's ``kill -9`` lands exactly there.

Readable with numpy alone: ``np.load("ROOT/chunks/00000007.feat.npy", mmap_mode="r")``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from robohorizon_nodes.data.atomic import atomic_write, fsync_dir

FORMAT_VERSION = 1
MANIFEST = "manifest.json"
FILE_KINDS = ("feat", "frames", "steps")
STAGING = "staging"
DROPPED_KEYS_KEPT = 1_000  # our choice: dropped episode keys remembered (a late chunk of one is refused by name)
TEST_PAUSE_ENV = "ROBOHORIZON_TEST_PAUSE_AT"
_pauses_seen: dict[str, int] = {}


def _pause_for_test(point: str) -> None:
    """Test-only crash point (module docstring): sleep forever at ``point`` if ``ROBOHORIZON_TEST_PAUSE_AT`` names it."""
    name, _, skip = os.environ.get(TEST_PAUSE_ENV, "").partition(":")
    if name != point:
        return
    _pauses_seen[point] = _pauses_seen.get(point, 0) + 1
    if _pauses_seen[point] <= int(skip or 0):
        return
    print(f"{TEST_PAUSE_ENV}: paused at {point}", file=sys.stderr, flush=True)
    while True:
        time.sleep(3600)


def _write_durable(path: Path, data: bytes, pause_point: str = "") -> None:
    """``data`` into ``path`` through :func:`robohorizon_nodes.data.atomic.atomic_write` (temp + fsync + rename +
    folder fsync); ``pause_point`` names the test-only crash point after the temp file is written and fsynced."""

    def write(f) -> None:
        f.write(data)
        if pause_point and os.environ.get(TEST_PAUSE_ENV):
            f.flush()
            os.fsync(f.fileno())
            _pause_for_test(pause_point)

    atomic_write(path, write)


def _npy_bytes(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(array), allow_pickle=False)
    return buf.getvalue()


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def committed_seeds(manifest: dict) -> dict[str, list[list[int]]]:
    """The manifest's ``committed_seeds`` ({pool: sorted inclusive [first, last] seed ranges}); a manifest written
    before the record existed starts it from the episodes it still lists."""
    if "committed_seeds" in manifest:
        return {pool: [list(r) for r in ranges] for pool, ranges in manifest["committed_seeds"].items()}
    out: dict[str, list[list[int]]] = {}
    for e in manifest.get("entries", []):
        out = with_seed(out, e.get("pool", "online"), int(e["seed"]))
    return out


def with_seed(seeds: dict[str, list[list[int]]], pool: str, seed: int) -> dict[str, list[list[int]]]:
    """``seeds`` with ``seed`` added to ``pool``'s ranges, neighbours merged (an actor's seeds are consecutive, so a
    pool holds about one range per actor plus one per gap a dropped episode left)."""
    ranges = sorted([list(r) for r in seeds.get(pool, [])] + [[seed, seed]])
    merged: list[list[int]] = []
    for lo, hi in ranges:
        if merged and lo <= merged[-1][1] + 1:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return dict(seeds, **{pool: merged})


def stored_layout(root: str | os.PathLike) -> dict | None:
    """The layout the replay at ``root`` was made with, or None where there is none yet."""
    path = Path(root) / MANIFEST
    return json.loads(path.read_text())["layout"] if path.is_file() else None


class ReplayStorageError(RuntimeError):
    """The files on disk disagree with the manifest (corruption), or the root holds another layout."""


class ReplayStorage:
    """Entries (one per stored episode) under ``root``; ``entries`` is in insertion order (oldest first)."""

    def __init__(self, root: str | os.PathLike, layout: dict[str, Any], verify: bool = True, read_only: bool = False):
        self.root, self.read_only = Path(root), bool(read_only)
        self.chunk_dir = self.root / "chunks"
        self.staging_dir = self.root / STAGING
        layout = json.loads(json.dumps(layout))  # tuples -> lists, as the manifest will hold it
        path = self.root / MANIFEST
        if self.read_only and not path.is_file():
            raise ReplayStorageError(f"{path}: no replay here to open read-only (a replay without an encoder "
                                     "cannot create one)")
        if not self.read_only:
            self.chunk_dir.mkdir(parents=True, exist_ok=True)
            self.staging_dir.mkdir(exist_ok=True)
        if path.is_file():
            self.manifest = json.loads(path.read_text())
            if self.manifest.get("format_version") != FORMAT_VERSION:
                raise ReplayStorageError(f"{path}: format_version {self.manifest.get('format_version')}, "
                                         f"expected {FORMAT_VERSION}")
            differ = sorted(k for k in set(layout) | set(self.manifest["layout"])
                            if layout.get(k) != self.manifest["layout"].get(k))
            if differ:
                raise ValueError(f"{self.root}: stored with another replay layout; differing: "
                                 + ", ".join(f"{k}={self.manifest['layout'].get(k)!r} (asked {layout.get(k)!r})"
                                             for k in differ))
        else:
            self.manifest = {"format_version": FORMAT_VERSION, "layout": layout, "feat_shape": None,
                             "next_id": 0, "online_steps_inserted": 0, "entries": []}
            self._replace_manifest(self.manifest)
        self._by_key = {e["key"]: e for e in self.manifest["entries"]}
        if not self.read_only:
            for tmp in self.root.glob(f".{MANIFEST}.tmp*"):  # a manifest replace torn by a crash: the old one holds
                tmp.unlink()
            self._remove_unlisted_files()
            self._remove_finished_staging()
        if verify:
            bad = self.verify()
            if bad:
                raise ReplayStorageError(f"{self.root}: files whose sha256 differs from the manifest: {bad}")

    # ---- reading -------------------------------------------------------------------------------------------
    @property
    def entries(self) -> list[dict]:
        return self.manifest["entries"]

    @property
    def feat_shape(self) -> tuple[int, int] | None:
        shape = self.manifest["feat_shape"]
        return None if shape is None else tuple(shape)

    @property
    def online_steps_inserted(self) -> int:
        """Steps of online episodes ever committed here (monotonic; a manifest written before the counter existed
        starts it at the online steps it still lists)."""
        if "online_steps_inserted" in self.manifest:
            return int(self.manifest["online_steps_inserted"])
        return sum(e["length"] for e in self.entries if e["pool"] == "online")

    @property
    def staged_chunks_dropped(self) -> int:
        """Staged chunks dropped as stale over the replay's life (:meth:`drop_staged`; survives restarts)."""
        return int(self.manifest.get("staged_chunks_dropped", 0))

    @property
    def staged_episodes_dropped(self) -> int:
        return int(self.manifest.get("staged_episodes_dropped", 0))

    def dropped_reason(self, episode_key: str) -> str | None:
        """Why ``episode_key``'s staged chunks were dropped (one of the newest ``DROPPED_KEYS_KEPT``), else None."""
        return dict(self.manifest.get("dropped_staged", [])).get(episode_key)

    def find(self, key: str) -> dict | None:
        return self._by_key.get(key)

    def path(self, entry: dict, kind: str) -> Path:
        return self.chunk_dir / entry["files"][kind]["name"]

    def load_feat(self, entry: dict) -> np.ndarray:
        """(C, T, N, D) float16, memory-mapped read-only (the page cache holds what sampling touches)."""
        return np.load(self.path(entry, "feat"), mmap_mode="r")

    def load_frames(self, entry: dict) -> np.ndarray:
        """(T, V, H, W, 3) uint8, memory-mapped read-only."""
        return np.load(self.path(entry, "frames"), mmap_mode="r")

    def load_steps(self, entry: dict) -> dict[str, np.ndarray]:
        with np.load(self.path(entry, "steps"), allow_pickle=False) as data:
            return {name: data[name] for name in data.files}

    def verify(self) -> list[str]:
        """Names of listed files whose bytes no longer hash to the manifest's sha256 (or that are missing)."""
        bad = []
        for entry in self.entries:
            for kind, rec in entry["files"].items():
                path = self.chunk_dir / rec["name"]
                if not path.is_file() or hashlib.sha256(path.read_bytes()).hexdigest() != rec["sha256"]:
                    bad.append(rec["name"])
        return bad

    def checksums(self) -> dict[str, str]:
        """{entry key: sha256 over its files' sha256s}: equal before and after a reopen."""
        return {e["key"]: hashlib.sha256("".join(e["files"][k]["sha256"] for k in FILE_KINDS).encode()).hexdigest()
                for e in self.entries}

    # ---- writing -------------------------------------------------------------------------------------------
    def append(self, record: dict, feat: np.ndarray, frames: np.ndarray, steps: dict[str, np.ndarray],
               evict_ids: list[int] = ()) -> dict:
        """Store one entry durably and drop ``evict_ids`` from the manifest; return the entry's record.

        Order: chunk files (durable) -> manifest replaced (durable; the insert is now acknowledged) -> files of the
        evicted entries removed (a crash before that leaves unlisted files, removed on the next open).
        """
        self._check_writable()
        entry = self.write_files(record, feat, frames, steps)
        evicted = [e for e in self.entries if e["id"] in set(evict_ids)]
        online = self.online_steps_inserted + (entry["length"] if entry["pool"] == "online" else 0)
        seeds = with_seed(committed_seeds(self.manifest), entry["pool"], int(entry["seed"]))
        manifest = dict(self.manifest, next_id=entry["id"] + 1, feat_shape=list(feat.shape[2:]),
                        online_steps_inserted=online, committed_seeds=seeds,
                        entries=[e for e in self.entries if e["id"] not in set(evict_ids)] + [entry])
        self._replace_manifest(manifest, pause_point="manifest")
        self.manifest = manifest
        self._by_key = {e["key"]: e for e in manifest["entries"]}
        for e in evicted:
            for kind in FILE_KINDS:
                self.path(e, kind).unlink(missing_ok=True)
        return entry

    def write_files(self, record: dict, feat: np.ndarray, frames: np.ndarray,
                    steps: dict[str, np.ndarray]) -> dict:
        """Step 1 of :meth:`append`: the chunk files, durable but not yet listed. Returns the entry record."""
        self._check_writable()
        if self.feat_shape is not None and tuple(feat.shape[2:]) != self.feat_shape:
            raise ValueError(f"encoder output: features {tuple(feat.shape[2:])} per frame, replay holds "
                             f"{self.feat_shape}")
        entry_id = self.manifest["next_id"]
        files = {}
        for kind, data in (("feat", _npy_bytes(feat)), ("frames", _npy_bytes(frames)), ("steps", _npz_bytes(steps))):
            name = f"{entry_id:08d}.{kind}.{'npz' if kind == 'steps' else 'npy'}"
            _write_durable(self.chunk_dir / name, data)
            files[kind] = {"name": name, "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
        return dict(record, id=entry_id, files=files)

    def _check_writable(self) -> None:
        if self.read_only:
            raise ReplayStorageError(f"{self.root}: opened read-only (a Replay without an encoder); nothing can be "
                                     "written")

    def _replace_manifest(self, manifest: dict, pause_point: str = "") -> None:
        self._check_writable()
        _write_durable(self.root / MANIFEST, json.dumps(manifest, separators=(",", ":")).encode(), pause_point)

    # ---- staged chunks -------------------------------------------------------------------------------------
    def stage(self, header: dict, arrays: dict[str, np.ndarray]) -> Path:
        """Write one chunk durably under ``staging/`` (named by ``header["key"]``); return its path."""
        self._check_writable()
        path = self.staging_path(header["key"])
        blob = np.frombuffer(json.dumps(header, sort_keys=True).encode(), np.uint8)
        _write_durable(path, _npz_bytes(dict(arrays, header=blob)), pause_point="stage")
        return path

    def staging_path(self, key: str) -> Path:
        return self.staging_dir / f"{hashlib.sha256(key.encode()).hexdigest()}.npz"

    def staged_headers(self) -> list[dict]:
        """Headers of every staged chunk on disk (reads only the small ``header`` member of each file)."""
        out = []
        if not self.staging_dir.is_dir():  # a read-only open of a replay that never staged a chunk
            return out
        for path in sorted(self.staging_dir.glob("*.npz")):
            with np.load(path, allow_pickle=False) as data:
                out.append(json.loads(data["header"].tobytes()))
        return out

    def load_staged(self, key: str) -> dict[str, np.ndarray]:
        with np.load(self.staging_path(key), allow_pickle=False) as data:
            return {name: data[name] for name in data.files if name != "header"}

    def remove_staged(self, keys: list[str]) -> None:
        """Drop staged chunks whose episode the manifest now lists (removal order does not matter: any left behind
        by a crash are removed on the next open), or one whose episode's commit was refused."""
        self._check_writable()
        for key in keys:
            self.staging_path(key).unlink(missing_ok=True)

    def drop_staged(self, episode_key: str, keys: list[str], reason: str) -> None:
        """Drop the staged chunks ``keys`` of ``episode_key`` (an episode that can never complete), durably:
        manifest first (the key, ``reason`` and the counters), then the files (module docstring)."""
        self._check_writable()
        dropped = [d for d in self.manifest.get("dropped_staged", []) if d[0] != episode_key]
        dropped = (dropped + [[episode_key, reason]])[-DROPPED_KEYS_KEPT:]
        manifest = dict(self.manifest, dropped_staged=dropped,
                        staged_chunks_dropped=self.staged_chunks_dropped + len(keys),
                        staged_episodes_dropped=self.staged_episodes_dropped + 1)
        self._replace_manifest(manifest)
        self.manifest = manifest
        for key in keys:
            self.staging_path(key).unlink(missing_ok=True)
        fsync_dir(self.staging_dir)

    def _remove_finished_staging(self) -> None:
        for path in self.staging_dir.iterdir():
            if path.suffix != ".npz":  # a torn write's temp file: that chunk was never acknowledged
                path.unlink()
        dropped = {d[0] for d in self.manifest.get("dropped_staged", [])}
        for header in self.staged_headers():
            if header["episode_key"] in self._by_key or header["episode_key"] in dropped:
                self.staging_path(header["key"]).unlink()

    def _remove_unlisted_files(self) -> None:
        listed = {rec["name"] for e in self.entries for rec in e["files"].values()}
        for path in self.chunk_dir.iterdir():
            if path.name not in listed:
                path.unlink()
