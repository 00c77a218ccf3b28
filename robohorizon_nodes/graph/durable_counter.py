"""A counter that never repeats a value across restarts: the learner's PolicyWeights version (strictly increasing
even when it resumes from a checkpoint older than its last publish) and the actor's episode ids (a restarted actor
must not reuse a (actor_id, episode_id) chunk key the replay already holds).

    versions = DurableCounter(run_dir / "policy_version.json")
    v = versions.next()      # written durably (temp + fsync + rename) before it is returned
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from robohorizon_nodes.train.atomic import atomic_write_json


class DurableCounter:
    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.value = int(json.loads(self.path.read_text())["value"]) if self.path.is_file() else 0

    def next(self) -> int:
        """value + 1, on disk before the caller can use it."""
        atomic_write_json(self.path, {"value": self.value + 1})
        self.value += 1
        return self.value

    def advance_to(self, floor: int) -> None:
        """Make the next value > ``floor`` (e.g. a version seen from an earlier learner without this file)."""
        if floor > self.value:
            atomic_write_json(self.path, {"value": int(floor)})
            self.value = int(floor)
