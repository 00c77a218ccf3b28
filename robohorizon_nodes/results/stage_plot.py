"""Where a task stops: per task, how far each agent's episodes get, stage by stage (ROS-free, read-only).

    plot_stage_profiles(records, "benchmarks/results/stages.png")            # every task of the records
    plot_stage_profiles(records, out, tasks=["put_item_in_drawer"])         # one panel row per task

One row per task, three panels: left, the share of the held-out evaluation episodes (`robohorizon eval`) in which
stage 1, 2, ... H was completed, one bar per agent (success is the last stage); middle and right, the training
episodes of each run -- trailing means (10 episodes) of the furthest completed stage and of the return against env
steps, from RUN/metrics.jsonl (the one-process trainer's "episode" records; a graph run's actor lines carry no
stage, so it has no line there). Returns are each run's own reward program's: compare a run's rise, not levels
across agents with different rewards.
For a long task at 0% success this is the curve that says where the agent stops: e.g. every agent grasps the item
(stage 1) but none opens the drawer first.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robohorizon_nodes.data.atomic import atomic_write
from robohorizon_nodes.results.recorded_paths import from_record
from robohorizon_nodes.train.metrics import read_metrics

TRAIL = 10
LINESTYLES = ("-", "--", ":", "-.")
HATCHES = ("", "//", "..", "xx")


def training_stages(run_dir: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(env steps at each training episode's end, its furthest completed stage, its return); empty if none."""
    rows = [r for r in read_metrics(Path(run_dir) / "metrics.jsonl")
            if r.get("kind") == "episode" and r.get("max_stage") is not None]
    return (np.array([r["env_steps"] for r in rows], float), np.array([r["max_stage"] for r in rows], float),
            np.array([r.get("return", np.nan) for r in rows], float))


def trailing_mean(x: np.ndarray, window: int = TRAIL) -> np.ndarray:
    c = np.cumsum(np.concatenate([[0.0], np.asarray(x, float)]))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def plot_stage_profiles(records: list[dict], out: str | os.PathLike, tasks: list[str] | None = None) -> Path:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    tasks = tasks or sorted({r["task"] for r in records})
    if not tasks:
        raise ValueError("no evaluated runs to plot")
    agents = sorted({r["agent"] for r in records})
    colours = {a: plt.cm.tab10(i % 10) for i, a in enumerate(agents)}
    fig, axes = plt.subplots(len(tasks), 3, figsize=(16, 3.2 * len(tasks)), squeeze=False)
    for (ax_bar, ax_train, ax_return), task in zip(axes, tasks):
        runs = sorted((r for r in records if r["task"] == task), key=lambda r: (r["agent"], r["run_dir"]))
        horizon = max([int(r.get("horizon") or len(r["eval"].get("stage_reached") or [])) for r in runs] + [1])
        width = 0.8 / max(len(runs), 1)
        nth_of_agent: dict[str, int] = {}
        for i, r in enumerate(runs):
            k = nth_of_agent[r["agent"]] = nth_of_agent.get(r["agent"], -1) + 1   # seeds of one agent: one colour,
            style, hatch = LINESTYLES[k % len(LINESTYLES)], HATCHES[k % len(HATCHES)]  # told apart by line/hatch
            reached = np.array(r["eval"].get("stage_reached") or [0.0] * horizon, float)
            xs = np.arange(1, len(reached) + 1) - 0.4 + (i + 0.5) * width
            ax_bar.bar(xs, 100 * reached, width=width, color=colours[r["agent"]], hatch=hatch, edgecolor="white",
                       label=f"{r['agent']} ({r['run_name']}: {r['budget'].get('env_steps', 0):,} env steps, "
                             f"{r['eval']['episodes']} ep)")
            for x, value in zip(xs, reached):          # the number on each bar: a 0 is shown, not just absent
                ax_bar.text(x, 100 * value + 1, f"{100 * value:.0f}", ha="center", fontsize=6)
            steps, stage, returns = training_stages(from_record(r["run_dir"]))
            if len(steps):
                ax_train.plot(steps, trailing_mean(stage), style, color=colours[r["agent"]], alpha=0.8,
                              label=f"{r['agent']} ({r['run_name']})")
                ax_return.plot(steps, trailing_mean(returns), style, color=colours[r["agent"]], alpha=0.8,
                               label=f"{r['agent']} ({r['run_name']}; {r['reward_source']['label']})")
        ax_bar.set_xticks(range(1, horizon + 1))
        ax_bar.set_xlabel("stage (the last = success)")
        ax_bar.set_ylabel("% of eval episodes")
        ax_bar.set_ylim(0, 103)
        ax_bar.set_title(f"{task}: stages completed on held-out seeds", fontsize=9)
        ax_bar.grid(alpha=0.3, axis="y")
        ax_bar.legend(fontsize=6, loc="upper right")
        ax_train.set_ylim(-0.1, horizon + 0.1)
        ax_train.set_xlabel("env steps")
        ax_train.set_ylabel(f"furthest stage (trailing {TRAIL} ep.)")
        ax_train.set_title(f"{task}: training episodes", fontsize=9)
        ax_train.grid(alpha=0.3)
        ax_return.set_xlabel("env steps")
        ax_return.set_ylabel(f"return (trailing {TRAIL} ep.)")
        ax_return.set_title(f"{task}: training return, each run's own reward", fontsize=9)
        ax_return.grid(alpha=0.3)
        for ax in (ax_train, ax_return):
            if ax.lines:
                ax.legend(fontsize=6, loc="best", framealpha=0.5)
    fig.tight_layout()

    out = Path(out)
    atomic_write(out, lambda f: fig.savefig(f, format="png", dpi=90))   # a reader never sees half a PNG
    plt.close(fig)
    return out
