"""Which learner state each published policy version is: ``RUN/learner/policy_versions.jsonl``, so an
evaluation round on version v is placed at the updates and env steps that v was trained for.

    log = PolicyVersionLog(run_dir / "learner" / VERSIONS_FILE)
    log.append(version=12, updates=120, env_steps=1_840)   # learner_node, before it publishes version 12
    log.lookup(12)   # -> {"version": 12, "updates": 120, "env_steps": 1840, "time_unix": ...}  (anyone, any time)

``PolicyWeights`` carries a version but not the learner's update count or env steps (msgs/ is fixed); the eval
actor needs both for its records, so the learner writes one JSON line per publish (append + flush + fsync, before
the message goes out, so a version an actor holds is always in the file). The learner checkpoints before it
publishes, so a learner killed at any point resumes from a state no older than the newest line: a newer version
never maps to fewer updates or env steps (:meth:`PolicyVersionLog.append` refuses a line that would). A line torn
by a kill is ended before the next one is appended, so it loses only itself. Readers take only what the file gained
since their last look (graph/progress.LogTail) and skip a torn line. ~80 bytes a version: 302k env steps at one
update per 16 and a publish every 10 updates is ~2,000 lines. The file lives on the learner's host: an eval pair
elsewhere finds no line and records no update count (module graph/eval_rounds.py).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from robohorizon_nodes.graph.progress import LogTail

VERSIONS_FILE = "policy_versions.jsonl"


class PolicyVersionLog:
    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._tail = LogTail(self.path)
        self._known: dict[int, dict] = {}

    def append(self, version: int, updates: int, env_steps: int) -> None:
        """One line for ``version``, durable before it returns; ValueError if the newest line already has a version
        >= ``version`` or more updates or env steps (a version must never step back in training)."""
        newest = self.newest()
        if newest is not None and (int(version) <= newest["version"] or int(updates) < newest["updates"]
                                   or int(env_steps) < newest["env_steps"]):
            raise ValueError(f"policy version {version} at {updates} updates / {env_steps} env steps would step back "
                             f"from version {newest['version']} at {newest['updates']} / {newest['env_steps']}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps({"version": int(version), "updates": int(updates), "env_steps": int(env_steps),
                           "time_unix": round(time.time(), 3)})
        with open(self.path, "ab") as f:
            torn = f.tell() > 0 and _last_byte(self.path) != b"\n"
            f.write((b"\n" if torn else b"") + line.encode() + b"\n")   # end a torn line: it loses only itself
            f.flush()
            os.fsync(f.fileno())
        self._known[int(version)] = json.loads(line)

    def ahead_of(self, updates: int) -> dict | None:
        """The newest line if it was published at more than ``updates`` updates (a learner whose checkpoint was
        lost must not publish until it has caught up), else None."""
        newest = self.newest()
        return newest if newest is not None and newest["updates"] > int(updates) else None

    def newest(self) -> dict | None:
        """The line with the highest version so far (None for an empty or missing file)."""
        self.lookup(-1)
        return self._known[max(self._known)] if self._known else None

    def lookup(self, version: int) -> dict | None:
        """The line of ``version`` (None if not in the file yet, or ever)."""
        for line in self._tail.new_lines():
            try:
                record = json.loads(line)
                self._known[int(record["version"])] = record
            except (ValueError, KeyError, TypeError):   # a torn or foreign line
                continue
        return self._known.get(int(version))


def _last_byte(path: Path) -> bytes:
    with open(path, "rb") as f:
        f.seek(-1, os.SEEK_END)
        return f.read(1)
