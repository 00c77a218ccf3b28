"""Success rate vs env steps across evaluated runs: one line per run, one colour per agent, one panel per task.

    plot_success_curves(records, "benchmarks/results/success_vs_env_steps.png")

Points of a line: the periodic and final evaluations the one-process trainer wrote into RUN/metrics.jsonl
(``kind == "eval"``: its own episodes per point, usually fewer than the final 50), then this evaluation (filled
marker, at the run's recorded env steps). A graph run has no periodic evaluations: it shows the final point only.
The BC baseline takes no env steps; its points sit at 0.
"""

from __future__ import annotations

import os
from pathlib import Path

from robohorizon_nodes.data.atomic import atomic_write
from robohorizon_nodes.results.recorded_paths import from_record
from robohorizon_nodes.train.metrics import read_metrics


def periodic_evals(run_dir: str | os.PathLike) -> list[dict]:
    """The run's own evaluation records (env_steps, success_rate, episodes, tag), oldest first; [] if none."""
    return [r for r in read_metrics(Path(run_dir) / "metrics.jsonl") if r.get("kind") == "eval"]


def plot_success_curves(records: list[dict], out: str | os.PathLike) -> Path:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    tasks = sorted({r["task"] for r in records})
    agents = sorted({r["agent"] for r in records})
    colours = {a: plt.cm.tab10(i % 10) for i, a in enumerate(agents)}
    fig, axes = plt.subplots(len(tasks) or 1, 1, figsize=(8, 3.2 * max(len(tasks), 1)), squeeze=False)
    for ax, task in zip(axes[:, 0], tasks):
        labelled = set()
        for r in sorted((r for r in records if r["task"] == task), key=lambda r: r["run_dir"]):
            points = periodic_evals(from_record(r["run_dir"]))
            xs = [p["env_steps"] for p in points] + [r["budget"].get("env_steps", 0)]
            ys = [100 * p["success_rate"] for p in points] + [100 * r["eval"]["success_rate"]]
            label = r["agent"] if r["agent"] not in labelled else None
            labelled.add(r["agent"])
            ax.plot(xs, ys, "-", color=colours[r["agent"]], alpha=0.6, label=label)
            ax.plot(xs[:-1], ys[:-1], "o", color=colours[r["agent"]], mfc="none", ms=4)
            ax.plot(xs[-1:], ys[-1:], "o", color=colours[r["agent"]], ms=7)
            ax.annotate(f"{r['run_name']} ({r['eval']['episodes']} ep)", (xs[-1], ys[-1]), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")
        ax.set_title(task, fontsize=9)
        ax.set_ylabel("success %")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("env steps (open: the run's own periodic evaluations; filled: robohorizon eval)")
    fig.tight_layout()

    out = Path(out)
    atomic_write(out, lambda f: fig.savefig(f, format="png", dpi=100))   # a reader never sees half a PNG
    plt.close(fig)
    return out
