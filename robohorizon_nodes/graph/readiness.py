"""Which supervised nodes serve, not only run. supervisord calls a program RUNNING once it has stayed up ``startsecs``
(15 s), while under load the replay needed 35-44 s and the learner 31-62 s before they served (measured). A node
serves once it has logged the last line of its ``__init__`` (its topics, services and timers are up then): the
``<name>_node ... ready`` line, or the recorder's ``recording [...] to ...`` and the playback driver's ``playing ...``.
So a RUNNING program is **ready** when its log holds such a line stamped at or after the start supervisord reports
for its current process, and **starting** until then; any other state is supervisord's, as it names it.

    states = launcher.program_states(run_dir)                  # supervisord's process info, by program
    NodeReadiness(SupervisorPaths(run_dir).log_dir).poll(states)   # {"replay": "ready", "learner": "starting"}
"""

from __future__ import annotations

import re
from pathlib import Path

from robohorizon_nodes.graph.progress import LogTail

READY_LINE = re.compile(r"\[INFO\] \[(?P<stamp>[0-9]+\.[0-9]+)\] \[[^\]]*\]: "
                        r"(?:\w+_node(?: \S+)? ready\b|recording \[|playing \d+ episode)")
READY, STARTING = "ready", "starting"


class NodeReadiness:
    """Follows each program's log (incrementally, across rotation: graph/progress.LogTail) for its newest ready
    line, so that polling every few seconds reads only what the logs gained."""

    def __init__(self, log_dir: str | Path):
        self.log_dir = Path(log_dir)
        self._tails: dict[str, LogTail] = {}
        self._ready_at: dict[str, float] = {}   # program -> stamp of its newest ready line

    def poll(self, states: dict[str, dict]) -> dict[str, str]:
        """Program name -> "ready", "starting" (RUNNING, no ready line since its process started) or supervisord's
        state name for a program that is not RUNNING. ``states``: supervisord's getAllProcessInfo by name."""
        out = {}
        for name, info in sorted(states.items()):
            tail = self._tails.setdefault(name, LogTail(self.log_dir / f"{name}.log"))
            for line in tail.new_lines():
                m = READY_LINE.search(line)
                if m:
                    self._ready_at[name] = float(m["stamp"])
            if info["statename"] != "RUNNING":
                out[name] = info["statename"]
            else:
                out[name] = READY if self._ready_at.get(name, -1.0) >= float(info["start"]) else STARTING
        return out


def format_readiness(readiness: dict[str, str]) -> str:
    """One line: how many programs are ready, then the others with their state, e.g. "5/7 ready; learner starting,
    actor_1 BACKOFF"."""
    others = [f"{name} {state}" for name, state in readiness.items() if state != READY]
    ready = sum(state == READY for state in readiness.values())
    return f"{ready}/{len(readiness)} ready" + (f"; {', '.join(others)}" if others else "")
