"""Durable file replacement: write to a temporary name, fsync, rename over the target, fsync the folder.

After :func:`atomic_write` returns, ``path`` holds the new content across a crash or power cut, and a reader never
sees a half-written file (at worst the old one). Every checkpoint, store index and manifest goes through here.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO, Callable


def fsync_dir(path: str | os.PathLike) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], object]) -> None:
    """Replace ``path`` with what ``write(f)`` writes to a binary file object."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    fsync_dir(path.parent)


def atomic_torch_save(obj, path: str | os.PathLike) -> None:
    import torch  # torch only for the callers that save torch objects

    atomic_write(path, lambda f: torch.save(obj, f))


def read_torch_checkpoint(path: str | os.PathLike) -> dict:
    """What :func:`atomic_torch_save` wrote, tensors on the CPU whatever device wrote them (so either kind of
    machine loads the other's)."""
    import torch  # torch only for the callers that read torch objects

    return torch.load(Path(path), map_location="cpu", weights_only=False)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Replace ``path`` with ``text`` (UTF-8), durably (:func:`atomic_write`)."""
    atomic_write(path, lambda f: f.write(text.encode("utf-8")))
