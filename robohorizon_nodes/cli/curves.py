"""Plot training-episode learning curves of several runs side by side (one-process and graph runs alike).

    robohorizon curves runs/pob/dreamer runs/pob/graph2 --out docs/images/graph_vs_in_process.png

Each RUN is a `robohorizon train --in-process` directory (metrics.jsonl) or a graph run directory
(start_graph.sh / `robohorizon train`: logs/actor_*.log). The PNG shows return and success of the training
(exploration) episodes, trailing means over --window episodes, against env steps and against wall time; a line
per run summarises each curve (episodes, env steps, minutes, last-window return and success). Held-out success
is `robohorizon eval`'s job, not this plot's.
"""

from __future__ import annotations

import argparse
import sys

from robohorizon_nodes.results.curves import episode_curve, plot_curves


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="+", metavar="RUN", help="run directories (LABEL=DIR names a curve)")
    parser.add_argument("--out", required=True, metavar="PNG", help="where to write the figure")
    parser.add_argument("--window", type=int, default=20, help="trailing mean over this many episodes (default 20)")
    parser.add_argument("--title", default="", help="figure title")


def run(args: argparse.Namespace) -> int:
    if args.window < 1:
        print(f"robohorizon curves: --window {args.window}: must be >= 1", file=sys.stderr)
        return 2
    curves = []
    for spec in args.runs:
        label, _, path = spec.rpartition("=") if "=" in spec else (None, "", spec)
        try:
            curves.append(episode_curve(path, label or None))
        except FileNotFoundError as exc:
            print(f"robohorizon curves: {exc}", file=sys.stderr)
            return 2
    for c in curves:
        if not len(c):
            print(f"{c.label}: no training episode recorded yet")
            continue
        ret, suc = c.smoothed(args.window)
        print(f"{c.label} ({c.kind}): {len(c)} episodes, {int(c.env_steps[-1])} env steps in "
              f"{c.wall_s[-1] / 60:.0f} min; last {min(args.window, len(c))} episodes: return {ret[-1]:.1f}, "
              f"success {suc[-1]:.2f}")
    print(f"wrote {plot_curves(curves, args.out, args.window, args.title)}")
    return 0
