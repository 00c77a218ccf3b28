"""Rebuild the results table (paper Table 1 layout) from the evaluated runs' JSON files.

Example:
    robohorizon table                                     # benchmarks/results/*.json -> benchmarks/results/TABLE.md
    robohorizon table --results DIR --plot                # + DIR/success_vs_env_steps.png
    robohorizon table --stages                            # + DIR/stages.png: stage by stage, where runs stop

Reads every *.json in --results that `robohorizon eval --results DIR` (one per run) or `--out` (several runs) wrote;
the same run evaluated twice counts once (the later evaluation). Rows: the short-horizon tasks (<= 2 stages in the
sim registry, the paper's 4 short RLBench tasks), their average, the long-horizon tasks, their average; columns: the
agents; a cell: success % mean ± std over training seeds (n runs). No cell without a JSON behind it; an average over
part of its group says how many tasks it covers. The header states each agent's budget per run, and a second table
lists every run behind the cells (budget, 95% interval, reward source, JSON file).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--results", default="benchmarks/results", metavar="DIR",
                        help="folder of result JSONs (default benchmarks/results)")
    parser.add_argument("--out", default=None, metavar="FILE", help="table file (default DIR/TABLE.md)")
    parser.add_argument("--plot", nargs="?", const="", default=None, metavar="PNG",
                        help="also plot success vs env steps (default DIR/success_vs_env_steps.png)")
    parser.add_argument("--stages", nargs="?", const="", default=None, metavar="PNG",
                        help="also plot, per task, the stages eval episodes completed and the training episodes' "
                             "furthest stage vs env steps (default DIR/stages.png; results/stage_plot.py)")


def run(args: argparse.Namespace) -> int:
    from robohorizon_nodes.results.results_table import load_results, write_table  # noqa: PLC0415

    folder = Path(args.results)
    if not folder.is_dir():
        print(f"robohorizon table: --results {folder}: no such folder", file=sys.stderr)
        return 2
    try:
        records = load_results(folder)
        path = write_table(folder, args.out)
    except (ValueError, KeyError) as exc:
        print(f"robohorizon table: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({len(records)} run(s))")
    if args.plot is not None:
        from robohorizon_nodes.results.results_plot import plot_success_curves  # noqa: PLC0415

        print(f"wrote {plot_success_curves(records, args.plot or folder / 'success_vs_env_steps.png')}")
    if args.stages is not None and records:
        from robohorizon_nodes.results.stage_plot import plot_stage_profiles  # noqa: PLC0415

        print(f"wrote {plot_stage_profiles(records, args.stages or folder / 'stages.png')}")
    return 0
