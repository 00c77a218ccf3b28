"""Which learner state each published policy version is: ``RUN/learner/policy_versions.jsonl`` (issue 11 eval).

    log = PolicyVersionLog(run_dir / "learner" / VERSIONS_FILE)
    log.append(version=12, updates=120, env_steps=1_840)   # learner_node, before it publishes version 12
    log.lookup(12)   # -> {"version": 12, "updates": 120, "env_steps": 1840, "time_unix": ...}  (anyone, any time)

``PolicyWeights`` carries a version but not the learner's update count or env steps (msgs/ is fixed); the eval
actor needs both for its records, so the learner writes one JSON line per publish (append + flush + fsync, before
the message goes out, so a version an actor holds is always in the file). Readers take only what the file gained
since their last look (graph/progress.LogTail) and skip a torn last line. ~80 bytes a version: 302k env steps at one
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
        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps({"version": int(version), "updates": int(updates), "env_steps": int(env_steps),
                           "time_unix": round(time.time(), 3)})
        with open(self.path, "a") as f:
            f.write(line + "\n")
            f.flush()
            os.fsync(f.fileno())

    def lookup(self, version: int) -> dict | None:
        """The line of ``version`` (None if not in the file yet, or ever)."""
        for line in self._tail.new_lines():
            try:
                record = json.loads(line)
                self._known[int(record["version"])] = record
            except (ValueError, KeyError, TypeError):   # a torn or foreign line
                continue
        return self._known.get(int(version))
