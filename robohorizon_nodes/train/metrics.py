"""Run metrics: one JSON line per record in RUN_DIR/metrics.jsonl, the same scalars in TensorBoard, the curve PNG.

    log = MetricsLog(run_dir)
    log.write("episode", env_steps=1200, values={"return": 3.1, "success": 0.0})
    plot_curve(run_dir / "metrics.jsonl", run_dir / "curve.png", title="phone_on_base")

Kinds: ``episode`` (an online episode), ``update`` (learner metrics, every few seconds), ``eval`` (a periodic or
final evaluation). Each line carries ``kind``, ``env_steps``, ``updates``, ``wall_s`` and the values.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path


class MetricsLog:
    def __init__(self, run_dir: str | os.PathLike, tensorboard: bool = True):
        self.path = Path(run_dir) / "metrics.jsonl"
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter  # noqa: PLC0415

            self._tb = SummaryWriter(str(Path(run_dir) / "tb"))
        self._start = time.monotonic()
        self.wall_offset_s = 0.0          # wall time of earlier sessions of a resumed run

    def write(self, kind: str, env_steps: int, updates: int, values: dict) -> dict:
        row = {"kind": kind, "env_steps": int(env_steps), "updates": int(updates),
               "wall_s": round(self.wall_offset_s + time.monotonic() - self._start, 3)}
        row.update({k: (float(v) if isinstance(v, (int, float)) else v) for k, v in values.items()})
        with open(self.path, "a") as f:
            f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
        if self._tb is not None:
            for k, v in values.items():
                if isinstance(v, (int, float)) and math.isfinite(float(v)):
                    self._tb.add_scalar(f"{kind}/{k}", float(v), int(env_steps))
            self._tb.flush()
        return row

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()


def read_metrics(path: str | os.PathLike) -> list[dict]:
    rows = []
    if not Path(path).is_file():
        return rows
    for line in Path(path).read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break                           # a torn last line after a crash
    return rows


def plot_curve(metrics_path: str | os.PathLike, out: str | os.PathLike, title: str = "", x: str = "env_steps") -> Path:
    """Return (online episodes, and eval means) and success rate (eval) against ``x`` (env_steps, or updates for
    the BC baseline, which takes no online steps)."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    rows = read_metrics(metrics_path)
    episodes = [r for r in rows if r["kind"] == "episode"]
    evals = [r for r in rows if r["kind"] == "eval"]
    fig, (ax_ret, ax_suc) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    if episodes:
        xs = np.array([r[x] for r in episodes])
        y = np.array([r["return"] for r in episodes])
        ax_ret.plot(xs, y, ".", color="tab:blue", alpha=0.35, label="online episode")
        if len(y) >= 5:
            k = max(5, len(y) // 20)
            ax_ret.plot(xs[k - 1:], np.convolve(y, np.ones(k) / k, mode="valid"), color="tab:blue",
                        label=f"online, mean of {k}")
    if evals:
        xe = [r[x] for r in evals]
        ax_ret.plot(xe, [r["return_mean"] for r in evals], "o-", color="tab:red", label="eval (no exploration)")
        ax_suc.plot(xe, [100 * r["success_rate"] for r in evals], "o-", color="tab:red",
                    label="eval success (any step)")
        ax_stage = ax_suc.twinx()
        ax_stage.plot(xe, [r["max_stage_mean"] for r in evals], "s--", color="tab:green",
                      label="eval furthest stage (mean)")
        ax_stage.set_ylabel("furthest completed stage", color="tab:green")
        ax_stage.set_ylim(-0.1, max(len([k for k in evals[-1] if k.startswith("stage_reached_")]), 1) + 0.1)
        ax_stage.legend(fontsize=7, loc="upper right")
        for r in evals:
            ax_suc.annotate(f"{r['episodes']:.0f} ep", (r[x], 100 * r["success_rate"]), fontsize=7)
    if episodes:
        ax_suc.plot([r[x] for r in episodes], [100 * r["success"] for r in episodes], "|", color="tab:blue", alpha=0.4,
                    label="online episode success")
    ax_ret.set_ylabel("return (gated program)")
    ax_suc.set_ylabel("success %")
    ax_suc.set_ylim(-3, 103)
    ax_suc.set_xlabel(x.replace("_", " "))
    for ax in (ax_ret, ax_suc):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    from robohorizon_nodes.data.atomic import atomic_write  # noqa: PLC0415

    out = Path(out)
    atomic_write(out, lambda f: fig.savefig(f, format="png", dpi=100))   # a reader never sees half a PNG
    plt.close(fig)
    return out
