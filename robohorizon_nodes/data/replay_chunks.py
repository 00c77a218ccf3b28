"""Chunked, idempotent inserts into the replay, keyed (actor_id, episode_id, chunk_index) (CONTRACT.md).

An actor sends an episode as consecutive chunks (Episode slices, ``last_chunk`` on the final one). Per chunk:

1. checked (:meth:`ChunkedInserts.check`, which a caller may also run alone, e.g. before its rate limiter): the
   replay's episode checks (shapes, dtypes, NaN/inf, resolution, view names, action width and range, joint count), a
   known task, at most ``ReplayConfig.max_message_bytes``, a demo only from ``ReplayConfig.demo_insert_actor_ids``,
   and the same episode-level fields (task, seed, demo flag, views, state names, joint width, description) as the
   episode's other chunks; a bad chunk raises ValueError, nothing is written. Every check the assembled episode
   meets at commit is a per-chunk check here, so a complete episode commits; should a commit still fail, the chunk
   that completed it is unstaged again before the ValueError propagates (a refusal stores nothing);
2. a key already staged or committed with the same content is a **duplicate**: nothing written, acknowledged as
   such; the same key with other content is refused (ValueError);
3. encoded (clean front frame + augmented copies, augmentation seeded by the chunk's key: ``Replay.encode``) and
   staged with its features, durably (``replay_storage``: temp + fsync + rename) -- only then does
   :meth:`ChunkedInserts.insert` return, so the reply that follows acknowledges a chunk that survives a crash.
   Encoding per chunk spreads the encoder's cost over the episode's calls (measured: a 200-step episode's
   1,000 frames encoded at once held the node ~5 s on a loaded 2-core machine; benchmarks/replay_service.py);
4. when the episode's last chunk is staged and every earlier index too, the chunks (and their features) are
   concatenated in index order (``meta`` from the last chunk, which the actor writes when the episode is over) and
   committed with the replay's one manifest replace; then the staged files are removed. A crash between 3 and 4 is finished on the
   next open (complete staged episodes are committed by the constructor), or by a retried chunk.

Hashes: a chunk's ``chunk_sha256`` covers its arrays, task, seed, names, description, meta, demo and last_chunk.

Stale staged chunks: an episode whose last chunk never arrives (its actor was killed while spooling it, its spool
dropped or the replay refused one of its chunks, its actor never came back) would stay staged forever. An actor
sends its chunks strictly in spool order, one at a time, the next only after the previous was acknowledged or
given up (ros/chunk_sender.py, graph/chunk_spool.py -- also after a restart, and episode ids never repeat:
graph/durable_counter.py). So once an actor's episode n is committed, none of its episodes m < n can complete: their
staged chunks are dropped at once, and a later chunk of one is refused naming the reason. An actor that never
returns sends nothing newer; its unfinished episode is dropped once ``ReplayConfig.stale_staged_after_chunks``
chunks of other episodes were staged by this process since its last chunk (a clock that stands still while the
replay is down or the rate limiter holds every actor back; it restarts at open). Drops are durable and counted
(``ReplayStorage.drop_staged``: manifest first, files after) and logged (``log``, default this module's logger).
What is never dropped: an actor's newest episode while it is being sent, and a complete episode whose commit failed
(``commit_errors``). The rule assumes one sender per ``actor_id`` (graph_spec gives each pair its own).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
from typing import Callable, Collection

import numpy as np

from robohorizon_nodes.data.episode import Episode
from robohorizon_nodes.data.replay import Replay, episode_sha256

_LOG = logging.getLogger(__name__)
_EPISODE_FIELDS = ("task", "seed", "demo", "view_names", "state_names", "joint_dim", "description")


@dataclasses.dataclass(frozen=True)
class ChunkResult:
    """What one insert did: ``status`` "staged" (stored, episode not complete yet), "committed" (stored and its
    episode is now in the replay) or "duplicate" (this key with this content was already there; nothing written)."""

    status: str
    message: str
    committed_steps: int = 0  # steps of the episode this insert completed (0 if none)

    @property
    def duplicate(self) -> bool:
        return self.status == "duplicate"


def episode_key(actor_id: str, episode_id: int) -> str:
    return json.dumps([str(actor_id), int(episode_id)])


def actor_episode(ep_key: str) -> tuple[str, int] | None:
    """(actor_id, episode_id) of an :func:`episode_key`; None for other keys (demos, whole-episode inserts)."""
    try:
        value = json.loads(ep_key)
    except ValueError:
        return None
    if isinstance(value, list) and len(value) == 2 and isinstance(value[0], str) and isinstance(value[1], int):
        return value[0], value[1]
    return None


def chunk_sha256(chunk: Episode, demo: bool, last_chunk: bool) -> str:
    extra = json.dumps([chunk.description, chunk.meta, bool(demo), bool(last_chunk)], sort_keys=True)
    return hashlib.sha256((episode_sha256(chunk) + extra).encode()).hexdigest()


class ChunkedInserts:
    """Chunk staging and episode assembly over ``replay`` (which owns the root); ``known_tasks`` None = any task.
    ``log`` gets one line per dropped stale episode."""

    def __init__(self, replay: Replay, known_tasks: Collection[str] | None = None,
                 log: Callable[[str], None] | None = None):
        if replay.storage.read_only:
            raise ValueError("ChunkedInserts: the replay was opened read-only (no encoder); it cannot take chunks")
        self.replay, self.storage = replay, replay.storage
        self.known_tasks = None if known_tasks is None else set(known_tasks)
        self.stale_after_chunks = int(replay.cfg.stale_staged_after_chunks)
        self._log = log or _LOG.warning
        self._chunks_staged = 0  # chunks this object staged: the staleness clock
        self._newest_committed: dict[str, int] = {}  # actor_id -> its highest committed episode id
        for entry in self.storage.entries:
            self._note_committed(entry["key"])
        self._staged: dict[str, dict[int, dict]] = {}  # episode key -> chunk index -> staged header
        self._touched: dict[str, int] = {}  # episode key -> _chunks_staged at its last chunk (0: at open)
        for header in self.storage.staged_headers():
            self._staged.setdefault(header["episode_key"], {})[header["chunk_index"]] = header
        self.commit_errors: dict[str, str] = {}  # episode key -> why its commit on open failed
        for ep_key in list(self._staged):
            if self._complete(ep_key):
                try:
                    self._commit(ep_key)
                except ValueError as exc:
                    self.commit_errors[ep_key] = str(exc)
        self._touched = {ep_key: 0 for ep_key in self._staged}
        self.drop_stale()

    @property
    def staged_chunks(self) -> int:
        return sum(len(c) for c in self._staged.values())

    @property
    def dropped_chunks(self) -> int:
        """Staged chunks dropped as stale over the replay's life (kept in its manifest)."""
        return self.storage.staged_chunks_dropped

    def insert(self, chunk: Episode, *, actor_id: str, episode_id: int, chunk_index: int, last_chunk: bool,
               demo: bool) -> ChunkResult:
        """Stage (durably) and, when its episode is complete, commit one chunk; see the module docstring."""
        self.check(chunk, actor_id=actor_id, demo=demo)
        ep_key = episode_key(actor_id, episode_id)
        key = json.dumps([str(actor_id), int(episode_id), int(chunk_index)])
        digest = chunk_sha256(chunk, demo, last_chunk)
        stored = self.storage.find(ep_key)
        if stored is not None:
            hashes = stored.get("chunk_sha256")
            if hashes is None:
                raise ValueError(f"episode {ep_key}: stored as a whole episode, not in chunks")
            if chunk_index >= len(hashes) or hashes[chunk_index] != digest:
                raise ValueError(f"chunk {key}: episode {ep_key} is complete ({len(hashes)} chunks) and this chunk "
                                 "differs from the stored one")
            return ChunkResult("duplicate", f"chunk {key}: already in the replay (episode committed)")
        stale = self.storage.dropped_reason(ep_key) or self._superseded(ep_key)
        if stale:
            raise ValueError(f"chunk {key}: episode {ep_key} can never complete and is not kept: {stale}")
        staged = self._staged.get(ep_key, {})
        if chunk_index in staged:
            if staged[chunk_index]["chunk_sha256"] != digest:
                raise ValueError(f"chunk {key}: already staged with different content")
            self._touched[ep_key] = self._chunks_staged
            return self._commit_if_complete(ep_key, ChunkResult("duplicate", f"chunk {key}: already staged"))
        fields = {"task": chunk.task, "seed": int(chunk.seed), "demo": bool(demo), "view_names": list(chunk.view_names),
                  "state_names": list(chunk.state_names), "joint_dim": int(chunk.joint_pos.shape[1]),
                  "description": chunk.description}
        self._check_consistent(ep_key, key, fields, chunk_index, last_chunk)
        header = {"key": key, "episode_key": ep_key, "chunk_index": int(chunk_index), "last_chunk": bool(last_chunk),
                  "chunk_sha256": digest, "length": len(chunk), "meta": chunk.meta, **fields}
        feat = self.replay.encode(chunk, key)
        self.storage.stage(header, dict(chunk.arrays(), feat=feat))
        self._staged.setdefault(ep_key, {})[int(chunk_index)] = header
        self._chunks_staged += 1
        self._touched[ep_key] = self._chunks_staged
        try:
            result = self._commit_if_complete(ep_key, ChunkResult("staged", f"chunk {key}: staged ({len(chunk)} steps)"))
        except ValueError:
            self.storage.remove_staged([key])
            del self._staged[ep_key][int(chunk_index)]
            if not self._staged[ep_key]:
                del self._staged[ep_key]
                self._touched.pop(ep_key, None)
            raise
        self.drop_stale()
        return result

    # ---- stale staged chunks (module docstring) --------------------------------------------------------------
    def drop_stale(self) -> list[str]:
        """Drop, durably, the staged chunks of every episode that can never complete; return their episode keys."""
        dropped = []
        for ep_key in list(self._staged):
            reason = self._superseded(ep_key) or self._idle(ep_key)
            if reason is None or ep_key in self.commit_errors:
                continue
            indices = sorted(self._staged[ep_key])
            self.storage.drop_staged(ep_key, [self._staged[ep_key][i]["key"] for i in indices], reason)
            del self._staged[ep_key]
            self._touched.pop(ep_key, None)
            dropped.append(ep_key)
            self._log(f"replay: dropped {len(indices)} staged chunk(s) (indices {indices}) of episode {ep_key}: "
                      f"{reason}")
        return dropped

    def _superseded(self, ep_key: str) -> str | None:
        actor_ep = actor_episode(ep_key)
        if actor_ep is None or actor_ep[0] not in self._newest_committed:
            return None
        actor, episode_id = actor_ep
        newest = self._newest_committed[actor]
        if episode_id >= newest:
            return None
        return (f"actor {actor!r} episode {newest} is committed, and an actor sends its episodes' chunks in order, "
                f"so episode {episode_id} would have been complete before it")

    def _idle(self, ep_key: str) -> str | None:
        others = self._chunks_staged - self._touched.get(ep_key, self._chunks_staged)
        if self.stale_after_chunks <= 0 or others <= self.stale_after_chunks:
            return None
        return (f"no chunk of it while {others} chunks of other episodes were staged "
                f"(stale_staged_after_chunks {self.stale_after_chunks})")

    def _note_committed(self, ep_key: str) -> None:
        actor_ep = actor_episode(ep_key)
        if actor_ep is not None:
            actor, episode_id = actor_ep
            self._newest_committed[actor] = max(episode_id, self._newest_committed.get(actor, episode_id))

    # ---- checks --------------------------------------------------------------------------------------------
    def check(self, chunk: Episode, *, actor_id: str, demo: bool) -> None:
        """Raise ValueError naming the reason unless ``chunk`` may be stored (step 1 of the module docstring, less the
        consistency with the episode's other chunks); writes nothing."""
        if demo and actor_id not in self.replay.cfg.demo_insert_actor_ids:
            raise ValueError(f"demo: actor_id {actor_id!r} may not insert into the demo pool (replay."
                             f"demo_insert_actor_ids {list(self.replay.cfg.demo_insert_actor_ids)}; the replay's "
                             "demo_store loader fills it)")
        nbytes = sum(a.nbytes for a in chunk.arrays().values())
        if nbytes > self.replay.cfg.max_message_bytes:
            raise ValueError(f"chunk: {nbytes} bytes, more than max_message_bytes {self.replay.cfg.max_message_bytes}")
        if self.known_tasks is not None and chunk.task not in self.known_tasks:
            raise ValueError(f"task: unknown task {chunk.task!r}; known: {sorted(self.known_tasks)}")
        self.replay.check_episode(chunk)

    def _check_consistent(self, ep_key: str, key: str, fields: dict, index: int, last: bool) -> None:
        staged = self._staged.get(ep_key, {})
        for other in staged.values():
            differ = [f for f in _EPISODE_FIELDS if other[f] != fields[f]]
            if differ:
                raise ValueError(f"chunk {key}: {', '.join(differ)} differ from chunk {other['chunk_index']} of the "
                                 "same episode")
        last_index = next((i for i, h in staged.items() if h["last_chunk"]), None)
        if last_index is not None and index > last_index:
            raise ValueError(f"chunk {key}: index beyond the episode's last chunk {last_index}")
        if last and staged and max(staged) > index:
            raise ValueError(f"chunk {key}: marked last but chunk {max(staged)} is already staged")

    # ---- commit --------------------------------------------------------------------------------------------
    def _complete(self, ep_key: str) -> bool:
        staged = self._staged.get(ep_key, {})
        last = [i for i, h in staged.items() if h["last_chunk"]]
        return bool(last) and all(i in staged for i in range(last[0] + 1))

    def _commit_if_complete(self, ep_key: str, result: ChunkResult) -> ChunkResult:
        if not self._complete(ep_key):
            return result
        length = self._commit(ep_key)
        return ChunkResult("duplicate" if result.duplicate else "committed",
                           f"{result.message}; episode {ep_key} complete: {length} steps committed", length)

    def _commit(self, ep_key: str) -> int:
        headers = [self._staged[ep_key][i] for i in range(len(self._staged[ep_key]))]
        parts = [self.storage.load_staged(h["key"]) for h in headers]
        first, last = headers[0], headers[-1]
        feat = np.concatenate([p.pop("feat") for p in parts], axis=1)  # (C, T, N, D) along time
        episode = Episode(task=first["task"], seed=first["seed"], state_names=tuple(first["state_names"]),
                          view_names=tuple(first["view_names"]), description=first["description"], meta=last["meta"],
                          **{name: np.concatenate([p[name] for p in parts]) for name in parts[0]})
        self.replay.insert(episode, demo=first["demo"], key=ep_key, chunk_sha256=[h["chunk_sha256"] for h in headers],
                           feat=feat)
        self.storage.remove_staged([h["key"] for h in headers])
        del self._staged[ep_key]
        self._touched.pop(ep_key, None)
        self._note_committed(ep_key)
        return len(episode)
