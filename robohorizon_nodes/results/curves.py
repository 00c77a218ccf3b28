"""Learning curves of training episodes, from either kind of run directory (ROS-free, read-only).

    curve = episode_curve("runs/pob/dreamer")      # one-process run: metrics.jsonl "episode" records
    curve = episode_curve("runs/pob/graph2")       # graph run: the actors' log lines (graph/progress.py's shape)
    # -> EpisodeCurve(env_steps, wall_s, returns, success, kind, label), arrays in the order episodes ended

Env steps are cumulative over every training episode of the run (all actors of a graph, in the order their
episodes ended by the log's timestamps); wall time counts from the run's first record. Exploration episodes only:
held-out success comes from ``robohorizon eval``. The graph's actor lines carry no stage, so only return and
success are compared across kinds.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from robohorizon_nodes.graph.progress import EPISODE_LINE, LOG_STAMP as _STAMP


@dataclasses.dataclass
class EpisodeCurve:
    label: str
    kind: str                 # "in_process" or "graph"
    env_steps: np.ndarray     # (E,) cumulative env steps when each episode ended
    wall_s: np.ndarray        # (E,) seconds since the run's first record
    returns: np.ndarray       # (E,)
    success: np.ndarray       # (E,) bool

    def __len__(self) -> int:
        return len(self.env_steps)

    def smoothed(self, window: int = 20) -> tuple[np.ndarray, np.ndarray]:
        """Trailing means of (return, success) over ``window`` episodes (fewer at the start)."""
        def trail(x):
            c = np.cumsum(np.concatenate([[0.0], np.asarray(x, float)]))
            n = np.minimum(np.arange(1, len(x) + 1), window)
            return (c[1:] - c[np.arange(1, len(x) + 1) - n]) / n
        return trail(self.returns), trail(self.success)


def episode_curve(run_dir: str | Path, label: str | None = None) -> EpisodeCurve:
    run = Path(run_dir)
    label = label or run.name
    if (run / "metrics.jsonl").is_file():
        return _in_process(run, label)
    if (run / "logs").is_dir() and list((run / "logs").glob("actor_*.log")):
        return _graph(run, label)
    raise FileNotFoundError(f"{run}: neither metrics.jsonl (a `robohorizon train --in-process` run) nor "
                            "logs/actor_*.log (a graph run) found")


def _in_process(run: Path, label: str) -> EpisodeCurve:
    rows = []
    for line in (run / "metrics.jsonl").read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a torn last line of a run that was killed
        if rec.get("kind") == "episode":
            rows.append((rec["env_steps"], rec["wall_s"], rec["return"], bool(rec["success"])))
    return _curve(label, "in_process", rows)


def _graph(run: Path, label: str) -> EpisodeCurve:
    events = []
    for log in sorted((run / "logs").glob("actor_*.log*")):
        for line in log.read_text(errors="replace").splitlines():
            m, t = EPISODE_LINE.search(line), _STAMP.search(line)
            if m and t:
                events.append((float(t["stamp"]), int(m["steps"]), float(m["ret"]), m["success"] == "True"))
    events.sort()
    first = _first_stamp(run / "logs") if events else 0.0
    steps = np.cumsum([e[1] for e in events]) if events else np.zeros(0)
    rows = [(int(s), t - first, r, ok) for s, (t, _, r, ok) in zip(steps, events)]
    return _curve(label, "graph", rows)


def _first_stamp(log_dir: Path) -> float:
    """The earliest ROS log timestamp of the graph's learner (its start: pretraining counts as run time)."""
    for name in ("learner.log", "replay.log"):
        path = log_dir / name
        if path.is_file():
            for line in path.read_text(errors="replace").splitlines():
                t = _STAMP.search(line)
                if t:
                    return float(t["stamp"])
    return 0.0


def _curve(label: str, kind: str, rows: list) -> EpisodeCurve:
    a = np.asarray(rows, dtype=float).reshape(-1, 4)
    return EpisodeCurve(label, kind, a[:, 0].astype(int), a[:, 1], a[:, 2], a[:, 3].astype(bool))


def plot_curves(curves: list[EpisodeCurve], out: str | Path, window: int = 20, title: str = "") -> Path:
    """Return and success (trailing means over ``window`` episodes) vs env steps and vs wall time, one PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharey="row")
    for c in curves:
        if not len(c):
            continue
        ret, suc = c.smoothed(window)
        name = f"{c.label} ({c.kind}, {len(c)} episodes)"
        axes[0, 0].plot(c.env_steps, ret, label=name)
        axes[1, 0].plot(c.env_steps, suc)
        axes[0, 1].plot(c.wall_s / 60.0, ret)
        axes[1, 1].plot(c.wall_s / 60.0, suc)
    axes[0, 0].set_ylabel(f"return (mean of last {window})")
    axes[1, 0].set_ylabel(f"success (mean of last {window})")
    axes[1, 0].set_xlabel("env steps (training episodes)")
    axes[1, 1].set_xlabel("wall time (min)")
    if axes[0, 0].get_legend_handles_labels()[0]:   # a run with no training episode (demos only) draws no line
        axes[0, 0].legend(fontsize=8)
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.suptitle(title or "training episodes")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
