"""The actor's on-disk spool of episode chunks not yet acknowledged by the replay: nothing
acknowledged is lost when either side crashes, and what was not acknowledged is sent again after a restart.

    spool = ChunkSpool("runs/x/actor_0/spool", max_bytes=512 << 20, max_chunks=2000)
    dropped = spool.put("actor_0/17/0", payload)    # durable before it returns; oldest dropped when full
    for key in spool.pending():                      # oldest first; after a restart too
        send(spool.read(key)) ... spool.ack(key)     # ack deletes the file

A chunk enters the spool before it is first sent, so an actor killed at any point re-sends every chunk the replay
has not acknowledged (the replay's inserts are idempotent, so a chunk acked just before the kill is only a
duplicate). Bounds: at most ``max_chunks`` files and ``max_bytes`` payload bytes; when a new chunk does not fit,
the oldest are dropped (and returned, for the caller to log) -- losing old data beats an actor that stops or a
disk that fills while the replay is away.

Files: ``<seq:012d>.chunk`` = ``MAGIC`` + one JSON header line ``{"key", "size", "sha256"}`` + the payload bytes,
written by temp file + fsync + rename. A file whose payload does not match its header (a torn disk) is
dropped on open with a reason in ``self.problems``.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from robohorizon_nodes.data.atomic import atomic_write

MAGIC = b"RHSPOOL1\n"


class ChunkSpool:
    def __init__(self, directory: str | os.PathLike, max_bytes: int, max_chunks: int):
        if max_bytes < 1 or max_chunks < 1:
            raise ValueError(f"spool: max_bytes and max_chunks must be >= 1, got {max_bytes}, {max_chunks}")
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.max_bytes, self.max_chunks = int(max_bytes), int(max_chunks)
        self._entries: dict[str, tuple[int, int]] = {}   # key -> (seq, payload size), insertion = seq order
        self.problems: list[str] = []
        self.dropped_total = 0
        self.bytes_used = 0        # payload bytes on disk
        self._next_seq = 0
        self._open()

    def _open(self) -> None:
        for stale in self.directory.glob(".*.tmp*"):
            stale.unlink()
        for path in sorted(self.directory.glob("*.chunk")):
            seq = int(path.stem)
            self._next_seq = max(self._next_seq, seq + 1)
            try:
                header, payload = self._parse(path.read_bytes())
            except ValueError as exc:
                self.problems.append(f"{path.name}: {exc}; dropped")
                path.unlink()
                continue
            self._entries[header["key"]] = (seq, len(payload))
            self.bytes_used += len(payload)

    @staticmethod
    def _parse(data: bytes) -> tuple[dict, bytes]:
        if not data.startswith(MAGIC):
            raise ValueError("not a spool file")
        end = data.find(b"\n", len(MAGIC))
        if end < 0:
            raise ValueError("no header line")
        header = json.loads(data[len(MAGIC):end])
        if not isinstance(header, dict) or not {"key", "size", "sha256"} <= set(header):
            raise ValueError("header lacks key/size/sha256")
        payload = data[end + 1:]
        if len(payload) != header["size"] or hashlib.sha256(payload).hexdigest() != header["sha256"]:
            raise ValueError(f"payload of {len(payload)} bytes does not match its header")
        return header, payload

    def _path(self, seq: int) -> Path:
        return self.directory / f"{seq:012d}.chunk"

    # ---- contents ------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, key: str) -> bool:
        return key in self._entries

    def pending(self) -> list[str]:
        """Keys not yet acknowledged, oldest first."""
        return list(self._entries)

    def read(self, key: str) -> bytes:
        return self._parse(self._path(self._entries[key][0]).read_bytes())[1]

    # ---- changes -------------------------------------------------------------------------------------------
    def put(self, key: str, payload: bytes) -> list[str]:
        """Store ``payload`` under ``key`` durably (a key already spooled is kept as it is); return the keys dropped
        to make room, oldest first (``key`` itself if it alone is larger than ``max_bytes``)."""
        if key in self._entries:
            return []
        if len(payload) > self.max_bytes:
            self.dropped_total += 1
            return [key]
        dropped = []
        while self._entries and (len(self._entries) >= self.max_chunks
                                 or self.bytes_used + len(payload) > self.max_bytes):
            oldest = next(iter(self._entries))
            self.ack(oldest)
            dropped.append(oldest)
        self.dropped_total += len(dropped)
        header = json.dumps({"key": key, "size": len(payload), "sha256": hashlib.sha256(payload).hexdigest()})
        seq = self._next_seq
        atomic_write(self._path(seq), lambda f: f.write(MAGIC + header.encode() + b"\n" + payload))
        self._next_seq += 1
        self._entries[key] = (seq, len(payload))
        self.bytes_used += len(payload)
        return dropped

    def ack(self, key: str) -> None:
        """The replay has the chunk: forget it (an unknown key is ignored: acks may repeat after retries)."""
        entry = self._entries.pop(key, None)
        if entry is not None:
            self.bytes_used -= entry[1]
            self._path(entry[0]).unlink(missing_ok=True)
