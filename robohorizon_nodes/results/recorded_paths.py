"""Paths as a result file records them: relative to the repository when they lie inside it, else absolute.

Result files (``benchmarks/results/*.json``) are committed and read on other machines and other checkouts, where
this checkout's absolute paths name nothing; a path inside the repository stays meaningful as ``runs/...``.

    to_record("/home/me/robohorizon/runs/pob/train")   -> "runs/pob/train"
    from_record("runs/pob/train")                      -> Path("/home/me/robohorizon/runs/pob/train")
"""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]


def to_record(path: str | os.PathLike | None, root: Path | None = None) -> str | None:
    """``path`` for a result file: POSIX, relative to ``root`` (default: the repository) when inside it, else
    absolute; None stays None."""
    if path is None:
        return None
    root = REPO_ROOT if root is None else root
    absolute = Path(path).expanduser().absolute()
    try:
        return absolute.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return str(absolute)


def from_record(path: str | os.PathLike, root: Path | None = None) -> Path:
    """A recorded path as a local one: relative ones are read against ``root`` (default: the repository),
    absolute ones as they are."""
    p = Path(path)
    return p if p.is_absolute() else (REPO_ROOT if root is None else root) / p
