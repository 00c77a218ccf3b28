"""Training progress of a running graph, read from its nodes' log files (ROS-free: `robohorizon train` uses it).

    progress = GraphProgress(run_dir)          # DIR/logs/<program>.log, written by supervisord (graph_spec names)
    snapshot = progress.poll()                 # reads whatever the logs gained since the last poll
    print(format_progress(snapshot, target_steps=20000))

Why log lines and not a service: replay_node's ``~/stats`` and every other live interface of the graph needs rclpy,
which core code and the CLI never import; the log lines are already there, one file per node, and survive a
restart of the reader. The two lines read (their producers must keep these shapes; tests/test_train_graph_cli.py
fails when they change):

- actor_node, per finished episode: ``episode <id>: <steps> steps, return <r>, success <True|False>,
  policy version <v>[, spool <n>]``
- learner_node, every ``log_every_s``: ``updates <u> (+<n> in <t> s), env steps <e>, version <v>, waiting for data
  <w>% of the time``

With the eval pair (``train.graph_eval``), ``actor_eval.log`` is not a training actor's: its episodes are not
counted; its records come from ``RUN/eval/metrics.jsonl`` (graph/eval_rounds.py), one ``eval`` row per round, into
``ProgressSnapshot.evals``.

A log that supervisord rotated (``logfile_maxbytes``) is noticed by its inode and read from the start of the new
file; the episodes of the rotated-away part stay counted. On ``--resume`` the logs of the earlier run are read from
their beginning, so the counts continue.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from collections import deque
from pathlib import Path

EPISODE_LINE = re.compile(r"episode (?P<id>\d+): (?P<steps>\d+) steps, return (?P<ret>[-+0-9.eE]+|nan), "
                          r"success (?P<success>True|False), policy version (?P<version>\d+)")
LEARNER_LINE = re.compile(r"updates (?P<updates>\d+) \(\+\d+ in [0-9.]+ s\), env steps (?P<env>\d+), "
                          r"version (?P<version>\d+), waiting for data (?P<wait>\d+)% of the time")
# rcutils' default console format, the stamp of every node log line: [INFO] [<epoch s>.<ns>] [node]: message
LOG_STAMP = re.compile(r"\[(?:DEBUG|INFO|WARN|ERROR|FATAL)\] \[(?P<stamp>[0-9]+\.[0-9]+)\]")
RECENT_EPISODES = 10     # the one-process loop's window for return / success
EVAL_PROGRAM = "actor_eval"          # graph_spec's eval actor: its episodes are evaluations, not training
EVAL_RECORDS = "eval/metrics.jsonl"  # graph/eval_rounds.py writes them there (RUN/...)


@dataclasses.dataclass
class ActorProgress:
    episodes: int = 0
    env_steps: int = 0
    policy_version: int = 0
    recent: deque = dataclasses.field(default_factory=lambda: deque(maxlen=RECENT_EPISODES))  # (return, success)


@dataclasses.dataclass
class LearnerProgress:
    updates: int = 0
    env_steps: int = 0          # as the learner counts them (the replay's online steps)
    version: int = 0
    wait_fraction: float | None = None     # of the last logging window; None before the first line


@dataclasses.dataclass
class ProgressSnapshot:
    actors: dict[str, ActorProgress]
    learner: LearnerProgress
    evals: list[dict] = dataclasses.field(default_factory=list)   # eval rows (train/metrics.py), oldest first

    @property
    def env_steps(self) -> int:
        """Env steps of every finished episode the actors logged."""
        return sum(a.env_steps for a in self.actors.values())

    @property
    def episodes(self) -> int:
        return sum(a.episodes for a in self.actors.values())

    def recent(self) -> list[tuple[float, bool]]:
        return [r for a in self.actors.values() for r in a.recent]


class LogTail:
    """The lines a growing (possibly rotated) text file gained since the last read; a partial last line waits."""

    def __init__(self, path: Path):
        self.path, self.offset, self.inode, self.partial = path, 0, None, b""

    def new_lines(self) -> list[str]:
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            return []
        if st.st_ino != self.inode or st.st_size < self.offset:  # rotated or truncated: the new file from its start
            self.inode, self.offset, self.partial = st.st_ino, 0, b""
        if st.st_size == self.offset:
            return []
        with open(self.path, "rb") as f:
            f.seek(self.offset)
            data = f.read(st.st_size - self.offset)
        self.offset += len(data)
        *lines, self.partial = (self.partial + data).split(b"\n")
        return [line.decode("utf-8", "replace") for line in lines]


class GraphProgress:
    """Accumulates the progress lines of ``run_dir/logs/actor_<i>.log`` and ``learner.log``."""

    def __init__(self, run_dir: str | os.PathLike):
        self.log_dir = Path(run_dir) / "logs"
        self.tails: dict[str, LogTail] = {}
        self.eval_tail = LogTail(Path(run_dir) / EVAL_RECORDS)
        self.snapshot = ProgressSnapshot(actors={}, learner=LearnerProgress())

    def poll(self) -> ProgressSnapshot:
        names = sorted(p.name.removesuffix(".log") for p in self.log_dir.glob("actor_*.log")
                       if p.name != f"{EVAL_PROGRAM}.log") + ["learner"]
        for name in names:
            tail = self.tails.setdefault(name, LogTail(self.log_dir / f"{name}.log"))
            for line in tail.new_lines():
                if name == "learner":
                    self._learner_line(line)
                else:
                    self._actor_line(name.removeprefix("actor_"), line)
        for line in self.eval_tail.new_lines():
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if row.get("kind") == "eval":
                self.snapshot.evals.append(row)
        return self.snapshot

    def _actor_line(self, pair: str, line: str) -> None:
        m = EPISODE_LINE.search(line)
        if m is None:
            return
        actor = self.snapshot.actors.setdefault(pair, ActorProgress())
        actor.episodes += 1
        actor.env_steps += int(m["steps"])
        actor.policy_version = int(m["version"])
        actor.recent.append((float(m["ret"]), m["success"] == "True"))

    def _learner_line(self, line: str) -> None:
        m = LEARNER_LINE.search(line)
        if m is None:
            return
        learner = self.snapshot.learner
        learner.updates, learner.env_steps, learner.version = int(m["updates"]), int(m["env"]), int(m["version"])
        learner.wait_fraction = int(m["wait"]) / 100.0


def format_progress(s: ProgressSnapshot, target_steps: int, env_steps_per_s: float, updates_per_s: float) -> str:
    """One line in the one-process loop's shape (train/loop.py), plus the policy version each actor runs."""
    recent = s.recent()
    ret = sum(r for r, _ in recent) / len(recent) if recent else float("nan")
    suc = sum(ok for _, ok in recent) / len(recent) if recent else float("nan")
    wait = "n/a" if s.learner.wait_fraction is None else f"{100 * s.learner.wait_fraction:.0f}%"
    versions = " ".join(f"actor{k} v{a.policy_version}" for k, a in sorted(s.actors.items())) or "no episode yet"
    last_eval = f" | last eval v{s.evals[-1]['policy_version']:.0f} success {s.evals[-1]['success_rate']:.2f}" \
        if s.evals else ""
    return (f"[graph] env {s.env_steps}/{target_steps} upd {s.learner.updates} ep {s.episodes} | "
            f"return(last {len(recent)}) {ret:.2f} success {suc:.2f} | {updates_per_s:.2f} upd/s "
            f"{env_steps_per_s:.1f} env/s | policy {versions} (learner v{s.learner.version}) | learner waiting {wait}"
            + last_eval)


def format_eval(row: dict) -> str:
    """One eval record (graph/eval_rounds.py) in the one-process loop's ``[eval periodic]`` shape."""
    stages = [row[k] for k in sorted((k for k in row if k.startswith("stage_reached_")), key=lambda k: int(k[14:]))]
    return (f"[eval periodic] policy v{row['policy_version']:.0f} (learner {row['updates']} updates, "
            f"{row['env_steps']} env steps): {row['episodes']:.0f} episodes (seeds from {row['seed_first']:.0f}): "
            f"success {100 * row['success_rate']:.0f}%, return {row['return_mean']:.2f}, furthest stage "
            f"{row['max_stage_mean']:.2f} (reached per stage: {', '.join(f'{100 * x:.0f}%' for x in stages)}), "
            f"{row['eval_s']:.0f} s")
