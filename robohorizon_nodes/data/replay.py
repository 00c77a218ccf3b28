"""The replay: demos and online episodes in two pools, with cached encoder features, sampled as fixed-length
sequences in DreamerV2's alignment (CONTRACT.md, "Replay batch").

What happens when an episode enters (:meth:`Replay.insert`), all before anything touches the disk:
1. validation: shapes, dtypes, finite values, resolution, view names, joint count, actions in the sim range
   (``data/action_space.py``: what the batch's policy units in [-1, 1] come from) (``ValueError`` naming the field);
2. key-horizon labels: keyframes by the Sense heuristic (``KeyHorizonSegmenter``) -> ``horizon_id`` and
   ``steps_to_horizon_end`` per step (:func:`horizon_labels`);
3. the front view plus ``augmented_copies`` shifted/jittered copies (:mod:`robohorizon_nodes.data.augment`,
   seeded by ``augment_seed`` and the episode's key) go through the frozen encoder once -> (C, T, N, D) float16;
4. chunk files + manifest written durably (:mod:`robohorizon_nodes.data.replay_storage`); the call returns after.

Sampling (MV-MWM's replay, MVMWM_DEFAULTS.md): ``round(batch_size * demo_fraction)`` sequences from the demo pool
(rows first, ``is_demo`` True: the BC loss's expert sequences) and the rest from the online pool, which also holds
the demos (``demos_in_online_pool``, as MV-MWM inserts them into its online replay; their steps there have
``is_demo`` False, as MV-MWM's BC uses only the demo batch). A sequence starts in a uniformly drawn episode at a
uniform step (``prioritize_ends``, off by default, clamps it to ``length - seq_len`` as DreamerV2: that starves
the first steps of short demos, replay_config.py) and, where that episode ends, continues at step 0 of another
uniformly drawn episode of the same pool, ``is_first`` marking the boundary -- no
padding (MV-MWM pads demos by repeating the last step; crossing boundaries needs no fake steps). One feature copy
(clean or augmented, uniformly) per sequence; ``clean=True`` takes the clean copy only.

Alignment: ``batch["action"][:, t] = to_policy(episode.action[t - 1])``, zeros where ``is_first``.

Threads: one inserting thread and any number of sampling threads may share a Replay (replay_node serves ``~/insert``
and ``~/sample`` on two executor threads, so a chunk being encoded never delays a batch). The in-memory index
changes only inside a short lock around the commit (manifest replace + loading the new episode's arrays); the
encoder runs outside it, and sampling holds it while it copies its rows.

Online encoder (``serve_frames=True``, AgentConfig.mae_online: the learner encodes with the MAE it trains): the
batch holds ``front`` (B, T, H, W, 3) uint8 -- per sequence the clean frames or, with probability
``augmented_copies / (1 + augmented_copies)`` (the cached copies' mix), a fresh shift/jitter of them -- and
``frames`` (B, T, V, H, W, 3) uint8 (the stored views, clean: the MAE's own batch) instead of ``feat``. Only the
clean copy's features are cached at insert then (for ``feat_shape``; augmented copies would be stale at once).
``serve_proprio=True`` (AgentConfig.proprio) adds ``proprio`` (B, T, PROPRIO_DIM) float32, the step's joint
positions and finger gap (data/episode.py ``proprio_vector``), stored with every episode.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
from typing import Any, Callable, Hashable, Protocol

import numpy as np

from robohorizon_nodes.data.action_space import ACTION_DIM, sim_range_violation, to_policy
from robohorizon_nodes.data.augment import shifted_jittered_copies
from robohorizon_nodes.data.episode import JOINT_DIM, PROPRIO_DIM, Episode, policy_views, proprio_vector
from robohorizon_nodes.data.replay_config import ReplayConfig, sample_batch_bytes
from robohorizon_nodes.data.replay_storage import ReplayStorage, stored_layout

Encoder = Callable[[np.ndarray], np.ndarray]  # (n, H, W, 3) uint8 -> (n, N, D) float32


class Segmenter(Protocol):
    """What the replay asks of Sense's keyframe segmenter (``sense.keyframes.KeyHorizonSegmenter``): an episode's
    keyframe indices first. The caller hands it in, so data/ stays below sense/."""

    def segment_episode(self, episode: Episode) -> tuple[list[int], Any]: ...

_FINITE_FIELDS = ("joint_pos", "joint_vel", "gripper_open", "gripper_opening_m", "action", "state", "reward")


def horizon_labels(keyframes: list[int], length: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-step key-horizon labels of one episode (CONTRACT.md).

    horizon_id[t] = number of keyframes <= t (a keyframe opens the next horizon; frame 0 .. first keyframe - 1 is
    horizon 0); steps_to_horizon_end[t] = (first keyframe strictly after t) - t, or length - t after the last one.
    Both (length,) int32; steps_to_horizon_end >= 1.
    """
    kf = np.asarray(sorted(keyframes), np.int64)
    t = np.arange(length)
    idx = np.searchsorted(kf, t, side="right")
    next_kf = np.append(kf, length)[idx]
    return idx.astype(np.int32), (next_kf - t).astype(np.int32)


def _canonical_key(key: Hashable | None, content_sha256: str) -> str:
    if key is None:  # no key: the content identifies the episode, so re-inserting the same data is a no-op
        return "sha256:" + content_sha256
    return key if isinstance(key, str) else json.dumps(list(key) if isinstance(key, tuple) else key)


def episode_sha256(episode: Episode) -> str:
    h = hashlib.sha256(f"{episode.task}|{episode.seed}|{list(episode.view_names)}".encode())
    for name, arr in episode.arrays().items():
        h.update(name.encode())
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


class Replay:
    """Disk-backed replay at ``root`` (created if missing; reopened with the same contents otherwise).

    encoder: ``(n, H, W, 3) uint8 -> (n, N, D) float32`` (CONTRACT.md); may be None for a read-only replay. An encoder
    of several cameras (``views``, train.policy_views) has them recorded in the manifest: the replay reopens only for
    the same cameras.
    segmenter: keyframes with the Sense config's thresholds (``KeyHorizonSegmenter.from_config(sense_cfg)``).
    max_delta_m: the sim's action limit (SimConfig), for policy-unit actions.
    serve_frames: batches hold uint8 ``front`` / ``frames`` for an online encoder instead of cached ``feat`` (the
    manifest records it: a replay is reopened in the mode it was made in). serve_proprio: batches hold ``proprio``.
    """

    def __init__(self, root: str | os.PathLike, cfg: ReplayConfig, encoder: Encoder | None,
                 segmenter: Segmenter, max_delta_m: float, seed: int = 0, serve_frames: bool = False,
                 serve_proprio: bool = False):
        cfg.validate()
        self.cfg, self.encoder, self.segmenter = cfg, encoder, segmenter
        self.max_delta_m = float(max_delta_m)
        self.serve_frames, self.serve_proprio = bool(serve_frames), bool(serve_proprio)
        self.feat_copies = 1 if self.serve_frames else 1 + cfg.augmented_copies   # cached feature copies per frame
        self._rng = np.random.default_rng(seed)
        layout = {"resolution": cfg.resolution, "stored_views": list(cfg.stored_views),
                  "augmented_copies": cfg.augmented_copies, "shift_pad_px": cfg.shift_pad_px,
                  "brightness_delta": cfg.brightness_delta, "contrast_range": cfg.contrast_range,
                  "augment_seed": cfg.augment_seed}
        if self.serve_frames:   # only then, so replays made before the option reopen unchanged
            layout["cached_features"] = "clean_only"
        # the cameras whose features are cached, so a replay is never reopened for another set of the same token
        # count; recorded only beside the front camera's default, so replays made before the option reopen unchanged
        if encoder is None:     # read-only: it inserts nothing, and reads whichever cameras the replay holds
            views = (stored_layout(root) or {}).get("policy_views")
        else:
            views = None if policy_views(encoder) == ("front",) else list(policy_views(encoder))
        if views is not None:
            layout["policy_views"] = views
            stored = stored_layout(root)
            if (stored is not None and "policy_views" not in stored
                    and dict(stored, policy_views=views) == json.loads(json.dumps(layout))):
                raise ValueError(
                    f"{root}: stored with another replay layout; differing: policy_views=None (asked {views}): it "
                    f"holds the front camera alone, or was written before replays named their cameras; if its "
                    f"features are of {views}, add \"policy_views\": {json.dumps(views)} to the layout in its "
                    f"manifest.json, else give the run another directory")
        self.storage = ReplayStorage(root, layout, verify=cfg.verify_on_open, read_only=encoder is None)
        self._loaded: dict[int, dict[str, Any]] = {}
        self._lock = threading.Lock()  # guards _loaded and the storage's entries against a concurrent commit
        for entry in self.storage.entries:
            self._load(entry)

    # ---- contents ------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.storage.entries)

    def __contains__(self, key: Hashable) -> bool:
        """``key`` as given to :meth:`insert` (str or tuple) or as it returned."""
        return key is not None and self.storage.find(_canonical_key(key, "")) is not None

    def num_steps(self, pool: str | None = None) -> int:
        """Stored steps; ``pool`` "demo" or "online" counts only the episodes inserted as such."""
        return sum(e["length"] for e in self.storage.entries if pool is None or e["pool"] == pool)

    @property
    def online_steps_inserted(self) -> int:
        """Online steps ever committed (kept in the manifest: survives restarts, eviction never lowers it) -- the
        env-step clock of the learner's update ratio; :meth:`num_steps` falls when old episodes are evicted."""
        return self.storage.online_steps_inserted

    @property
    def episodes(self) -> list[dict]:
        """Manifest records, oldest first (key, pool, task, seed, length, keyframes, files...)."""
        return list(self.storage.entries)

    @property
    def feat_shape(self) -> tuple[int, int] | None:
        return self.storage.feat_shape

    def checksums(self) -> dict[str, str]:
        return self.storage.checksums()

    def verify(self) -> list[str]:
        return self.storage.verify()

    # ---- insert --------------------------------------------------------------------------------------------
    def insert(self, episode: Episode, demo: bool, key: Hashable | None = None,
               front_feat: np.ndarray | None = None, chunk_sha256: list[str] | None = None,
               feat: np.ndarray | None = None) -> str:
        """Store ``episode`` durably (fsynced) and return its key; a key already stored is a no-op.

        key: str or tuple (e.g. (actor_id, episode_id)); None = the episode's content hash. The same key with
        different content raises ValueError. A malformed episode raises ValueError naming the field; nothing stored.
        front_feat: (T, N, D) the encoder's features of the clean front frames if the caller already has them
        (the actor encodes every frame to act), so only the augmented copies are encoded here.
        chunk_sha256: the episode arrived in chunks (data/replay_chunks.py): their content hashes, kept in the record
        so a retried chunk of a stored episode is recognised.
        feat: (feat_copies, T, N, D) float16 from :meth:`encode` already (chunks are encoded as they arrive).
        """
        self.check_episode(episode)
        content = episode_sha256(episode)
        key = _canonical_key(key, content)
        existing = self.storage.find(key)
        if existing is not None:
            if existing["content_sha256"] != content:
                raise ValueError(f"key {key!r}: already stored with different content")
            return key
        keyframes, _ = self.segmenter.segment_episode(episode)
        horizon_id, steps_to_end = horizon_labels(keyframes, len(episode))
        if feat is None:
            feat = self.encode(episode, key, front_feat)
        elif feat.shape[:2] != (self.feat_copies, len(episode)) or feat.dtype != np.float16:
            raise ValueError(f"feat: expected float16 ({self.feat_copies}, {len(episode)}, N, D), "
                             f"got {feat.dtype} {feat.shape}")
        views = [episode.view_names.index(v) for v in self.cfg.stored_views]
        steps = {"action": episode.action, "reward": episode.reward, "success": episode.success,
                 "horizon_id": horizon_id, "steps_to_horizon_end": steps_to_end,
                 "joint_vel": episode.joint_vel, "gripper_open": episode.gripper_open,
                 "proprio": proprio_vector(episode.joint_pos, episode.gripper_opening_m)}
        record = {"key": key, "pool": "demo" if demo else "online", "task": episode.task, "seed": int(episode.seed),
                  "length": len(episode), "keyframes": [int(k) for k in keyframes], "content_sha256": content}
        if chunk_sha256 is not None:
            record["chunk_sha256"] = list(chunk_sha256)
        with self._lock:
            entry = self.storage.append(record, feat, episode.images[:, views], steps,
                                        evict_ids=self._eviction(len(episode)))
            for gone in set(self._loaded) - {e["id"] for e in self.storage.entries}:
                del self._loaded[gone]
            self._load(entry)
        return key

    def check_episode(self, episode: Episode) -> None:
        """Raise ValueError naming the field unless ``episode`` (or a chunk of one) is storable here."""
        episode.validate()
        if len(episode) < 1:
            raise ValueError("Episode.images: the episode has no steps")
        if episode.images.shape[2:4] != (self.cfg.resolution, self.cfg.resolution):
            raise ValueError(f"Episode.images: resolution {episode.images.shape[2:4]}, replay stores "
                             f"{self.cfg.resolution} x {self.cfg.resolution}")
        missing = [v for v in self.cfg.stored_views if v not in episode.view_names]
        if missing:
            raise ValueError(f"Episode.view_names: {list(episode.view_names)} lacks {missing}")
        if episode.action.shape[1] != ACTION_DIM:
            raise ValueError(f"Episode.action: expected {ACTION_DIM} columns, got {episode.action.shape[1]}")
        for name in ("joint_pos", "joint_vel"):  # every stored episode keeps its proprio (data/episode.py)
            if getattr(episode, name).shape[1] != JOINT_DIM:
                raise ValueError(f"Episode.{name}: expected {JOINT_DIM} columns (7 arm + 2 finger joints), "
                                 f"got {getattr(episode, name).shape[1]}")
        for name in _FINITE_FIELDS:
            if not np.all(np.isfinite(getattr(episode, name))):
                raise ValueError(f"Episode.{name}: holds NaN or inf")
        outside = sim_range_violation(episode.action, self.max_delta_m)
        if outside:
            raise ValueError(f"Episode.action: {outside}")

    def encode(self, episode: Episode, key: str, front_feat: np.ndarray | None = None) -> np.ndarray:
        """(C, T, N, D) float16: copy 0 the clean views, copies 1.. augmented; each image encoded once. The views
        are the encoder's (``policy_views``: the front alone, or several cameras each augmented with its own draws,
        their tokens stacked); ``front_feat`` is copy 0 already encoded. The augmentation is a function of
        (augment_seed, key)."""
        augmented = self.feat_copies - 1
        if self.encoder is None and (front_feat is None or augmented):
            raise ValueError("encoder: this replay was opened without one and cannot insert")
        cfg = self.cfg
        views = policy_views(self.encoder)
        missing = [v for v in views if v not in episode.view_names]
        if missing:
            raise ValueError(f"Episode.view_names: {list(episode.view_names)} lacks {missing}, which the policy reads")
        rng = np.random.default_rng([cfg.augment_seed, int(hashlib.sha256(key.encode()).hexdigest()[:15], 16)])
        per_view = []
        for view in views:
            clean = episode.images[:, episode.view_names.index(view)]
            aug = shifted_jittered_copies(clean, augmented, cfg.shift_pad_px, cfg.brightness_delta,
                                          cfg.contrast_range, rng)
            per_view.append((aug if front_feat is not None else np.concatenate([clean[None], aug]))
                            .reshape(-1, *clean.shape[1:]))
        parts = [] if front_feat is None else [np.asarray(front_feat, np.float32)]
        if front_feat is not None and (parts[0].ndim != 3 or len(parts[0]) != len(episode)):
            raise ValueError(f"front_feat: expected (T={len(episode)}, tokens, D), got {parts[0].shape}")
        for i in range(0, len(per_view[0]), cfg.encode_batch):
            chunks = [images[i:i + cfg.encode_batch] for images in per_view]
            out = np.asarray(self.encoder(chunks[0]) if views == ("front",) else self.encoder.encode_views(chunks))
            if out.ndim != 3 or out.shape[0] != len(chunks[0]):
                raise ValueError(f"encoder output: expected (n, tokens, D) for n images, got {out.shape}")
            parts.append(out)
        if any(p.shape[1:] != parts[0].shape[1:] for p in parts):
            raise ValueError(f"front_feat: {parts[0].shape[1:]} per frame, the encoder gives {parts[-1].shape[1:]}")
        feat = np.concatenate(parts).astype(np.float16)
        if not np.all(np.isfinite(feat)):
            raise ValueError("encoder output or front_feat: NaN or inf (or beyond float16 range)")
        return feat.reshape(self.feat_copies, len(episode), *feat.shape[1:])

    def _eviction(self, new_length: int) -> list[int]:
        """Oldest online episodes to drop so the replay fits ``capacity_steps`` with the new one; demos stay."""
        excess = self.num_steps() + new_length - self.cfg.capacity_steps
        evict = []
        for e in self.storage.entries:
            if excess <= 0:
                break
            if e["pool"] == "online":
                evict.append(e["id"])
                excess -= e["length"]
        return evict

    def _load(self, entry: dict) -> None:
        steps = self.storage.load_steps(entry)
        action_in = np.zeros_like(steps["action"])
        action_in[1:] = to_policy(steps["action"][:-1], self.max_delta_m)
        loaded = {
            "feat": self.storage.load_feat(entry), "action": action_in,
            "reward": steps["reward"].astype(np.float32), "success": steps["success"].astype(bool),
            "horizon_id": steps["horizon_id"], "steps_to_horizon_end": steps["steps_to_horizon_end"],
            "length": entry["length"], "demo": entry["pool"] == "demo"}
        if self.serve_frames:
            loaded["frames"] = self.storage.load_frames(entry)   # (T, V, H, W, 3) uint8, memory-mapped
        if self.serve_proprio:
            if "proprio" not in steps:
                raise ValueError(f"replay episode {entry['key']!r} was stored without proprioception (before "
                                 f"agent.proprio existed); start a new replay directory to use agent.proprio")
            loaded["proprio"] = steps["proprio"].astype(np.float32)
        self._loaded[entry["id"]] = loaded

    # ---- sample --------------------------------------------------------------------------------------------
    def batch_bytes(self, batch_size: int, seq_len: int) -> int:
        """Bytes of a batch of ``batch_size`` x ``seq_len`` as replay_node sends it: float16 features (none while
        the replay is empty) or, serving frames, every stored view and the front view as uint8; the proprioception
        when served; four float32 actions, a float32 reward, three bools and two int32 labels a step."""
        return sample_batch_bytes(self.cfg, batch_size, seq_len, self.feat_shape, self.serve_frames,
                                  self.serve_proprio)

    def sample_size_refusal(self, batch_size: int, seq_len: int) -> str | None:
        """Why a batch of this size can never be served (None if it can): fewer than one sequence or step, more
        than ``max_sample_sequences`` sequences, or a reply over ``max_message_bytes``. A request refused here
        would be refused again at any time, so its reason says so (a rate-limit refusal says "wait")."""
        b, t_len, cfg = int(batch_size), int(seq_len), self.cfg
        never = "; this request can never be served (ask for fewer or shorter sequences)"
        if b < 1 or t_len < 1:
            return f"batch of {b} x {t_len}: batch_size and sequence_length must be >= 1{never}"
        if b > cfg.max_sample_sequences:
            return f"batch of {b} sequences: more than max_sample_sequences {cfg.max_sample_sequences}{never}"
        if self.batch_bytes(b, t_len) > cfg.max_message_bytes:
            return (f"batch of {b} x {t_len} ({self.batch_bytes(b, t_len)} bytes) exceeds max_message_bytes "
                    f"{cfg.max_message_bytes}{never}")
        return None

    def sample(self, batch_size: int | None = None, seq_len: int | None = None, clean: bool = False,
               demo_only: bool = False, rng: np.random.Generator | None = None,
               feat_dtype: type = np.float32) -> dict[str, np.ndarray]:
        """A batch of B sequences x T steps as CONTRACT.md's table; demo-pool rows first.

        feat_dtype: float32 (CONTRACT.md) or float16, the stored precision (exact; what the service sends).
        demo_only: every sequence from the demo pool (MV-MWM's demo-only pretraining). clean: the clean feature
        copy only (evaluation, tests). Raises RuntimeError when the pools needed hold no episode.
        """
        with self._lock:
            return self._sample(batch_size or self.cfg.batch_size, seq_len or self.cfg.seq_len, clean, demo_only,
                                rng or self._rng, feat_dtype)

    def _sample(self, b: int, t_len: int, clean: bool, demo_only: bool, rng: np.random.Generator,
                feat_dtype: type) -> dict[str, np.ndarray]:
        demo_ids = [i for i, x in self._loaded.items() if x["demo"]]
        online_ids = [i for i, x in self._loaded.items() if not x["demo"] or self.cfg.demos_in_online_pool]
        if demo_only or not online_ids:
            n_demo = b
        else:
            n_demo = int(round(b * self.cfg.demo_fraction)) if demo_ids else 0
        if (n_demo and not demo_ids) or (n_demo < b and not online_ids):
            raise RuntimeError(f"replay holds {len(demo_ids)} demo and {len(online_ids)} online episodes: "
                               f"cannot sample {n_demo} demo + {b - n_demo} online sequences")
        out = {"action": np.empty((b, t_len, ACTION_DIM), np.float32),
               "reward": np.empty((b, t_len), np.float32), "is_first": np.zeros((b, t_len), bool),
               "is_demo": np.zeros((b, t_len), bool), "success": np.empty((b, t_len), bool),
               "horizon_id": np.empty((b, t_len), np.int32), "steps_to_horizon_end": np.empty((b, t_len), np.int32)}
        per_step = ["action", "reward", "success", "horizon_id", "steps_to_horizon_end"]
        if self.serve_frames:
            r, views = self.cfg.resolution, len(self.cfg.stored_views)
            out["frames"] = np.empty((b, t_len, views, r, r, 3), np.uint8)
            per_step.append("frames")
        else:
            out["feat"] = np.empty((b, t_len, *self.feat_shape), feat_dtype)
        if self.serve_proprio:
            out["proprio"] = np.empty((b, t_len, PROPRIO_DIM), np.float32)
            per_step.append("proprio")
        copies = 1 + self.cfg.augmented_copies
        row_copies = []
        for row in range(b):
            pool = demo_ids if row < n_demo else online_ids
            out["is_demo"][row] = row < n_demo
            copy = 0 if clean else int(rng.integers(copies))
            row_copies.append(copy)
            for eid, start, t0, n in self._segments(pool, t_len, rng):
                ep = self._loaded[eid]
                if not self.serve_frames:
                    out["feat"][row, t0:t0 + n] = ep["feat"][copy, start:start + n]
                for name in per_step:
                    out[name][row, t0:t0 + n] = ep[name][start:start + n]
                out["is_first"][row, t0] = start == 0
        if self.serve_frames:
            out["front"] = self._front_views(out["frames"], row_copies, rng)
        return out

    def _front_views(self, frames: np.ndarray, row_copies: list[int], rng: np.random.Generator) -> np.ndarray:
        """(B, T, H, W, 3) uint8 front frames of a frames batch: row i clean where ``row_copies[i]`` is 0 (the
        clean copy's index), else augmented afresh -- the mix the cached copies have."""
        cfg = self.cfg
        front = frames[:, :, list(cfg.stored_views).index("front")].copy()
        for row, copy in enumerate(row_copies):
            if copy > 0:
                front[row] = shifted_jittered_copies(front[row], 1, cfg.shift_pad_px, cfg.brightness_delta,
                                                     cfg.contrast_range, rng)[0]
        return front

    def _segments(self, pool: list[int], t_len: int, rng: np.random.Generator):
        """(episode id, start step, offset in the sequence, steps) pieces filling one sequence of ``t_len``."""
        t0, eid = 0, pool[int(rng.integers(len(pool)))]
        length = self._loaded[eid]["length"]
        start = int(rng.integers(length))
        if self.cfg.prioritize_ends:
            start = min(start, max(length - t_len, 0))
        while t0 < t_len:
            n = min(length - start, t_len - t0)
            yield eid, start, t0, n
            t0 += n
            eid = pool[int(rng.integers(len(pool)))]
            length, start = self._loaded[eid]["length"], 0
