"""Evaluate trained runs like the paper: success rate of the front-view policy over held-out seeds.

Example:
    robohorizon eval --run runs/pob/dreamer --episodes 50                        # one run, a line + JSON on stdout
    robohorizon eval --run runs/s0 --run runs/s1 --run runs/s2 --out eval.json   # 3 training seeds: mean ± std
    robohorizon eval --run runs/pob/dreamer --results benchmarks/results --agent robohorizon   # + TABLE.md rebuilt
    robohorizon eval --run runs/pob/dreamer --episodes 10 --video 2 --video-dir videos/      # MP4s of 2 episodes

--run DIR is either kind of training run: the one-process trainer's (`robohorizon train --in-process`: run.json,
checkpoint/learner.pt) or a graph run (start_graph.sh / `robohorizon train`: config.yaml, learner/learner.pt). The
policy is rebuilt from the learner checkpoint, runs without exploration (the actor's mode) on the run's own env
settings and episode limit, from the front camera through the run's frozen KMV-MAE; an episode succeeds if any step
succeeds (MV-MWM); returns are the run's reward program's. Seeds are --seed-base + 0..N-1 and are checked against
every demo seed and every training-episode seed the run recorded (its demo store, loop_state / actor counters and the
replay's manifest, whose `committed_seeds` keeps evicted episodes' seeds): an overlap is an error, not a warning.

Several --run of the same task and agent are training seeds: the summary gives mean ± std (sample std) across them.
Output: a line per run and per (task, agent); --out FILE: JSON with every episode, every run and the aggregate;
--results DIR: one JSON per run there (<task>__<agent>__<run>.json) and DIR/TABLE.md rebuilt (`robohorizon table`).
Each run's JSON records the reward source (program sha256, backend, whether it is the plan compiler's) and the
budget as the run recorded it (env steps, updates, wall time). Exit status: 0, 2 bad input (a bad run dir, seeds
that overlap).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

OUT_FORMAT = "robohorizon-eval/1"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", action="append", required=True, metavar="DIR",
                        help="a training run directory (repeat for training seeds of one task/agent, or several)")
    parser.add_argument("--episodes", type=int, default=50, metavar="N", help="episodes per run (default 50)")
    parser.add_argument("--seed-base", type=int, default=10_000, metavar="S",
                        help="evaluation seeds S..S+N-1 (default 10000, the trainer's eval_seed_base)")
    parser.add_argument("--agent", default=None, metavar="LABEL",
                        help="the table column these runs go in (default: the trainer's agent kind, dreamer or bc)")
    parser.add_argument("--out", default=None, metavar="FILE", help="write the whole result (JSON) here")
    parser.add_argument("--results", default=None, metavar="DIR",
                        help="write one JSON per run into DIR and rebuild DIR/TABLE.md (e.g. benchmarks/results)")
    parser.add_argument("--video", type=int, default=0, metavar="K", help="MP4 of the first K episodes of each run")
    parser.add_argument("--video-dir", default=None, metavar="DIR",
                        help="where the MP4s go (default: beside --out, else beside --results, else ./eval_videos)")
    parser.add_argument("--plot", default=None, metavar="PNG", help="success vs env steps of these runs")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--quiet", action="store_true", help="no line per episode")


def _fail(message: str) -> int:
    print(f"robohorizon eval: {message}", file=sys.stderr)
    return 2


def summary_line(r: dict) -> str:
    e, b = r["eval"], r["budget"]
    wins = int(round(e["success_rate"] * e["episodes"]))
    lo, hi = r["success_ci95"]
    wall = f"{b['wall_s'] / 60:.0f} min" if b.get("wall_s") is not None else "wall time not recorded"
    stages = ", ".join(f"{100 * s:.0f}%" for s in e["stage_reached"])
    return (f"{r['task']} | {r['agent']} | {r['run_name']} ({r['kind']}, training seed {r['training_seed']}): success "
            f"{100 * e['success_rate']:.0f}% ({wins}/{e['episodes']}, 95% CI {100 * lo:.0f}-{100 * hi:.0f}%), "
            f"stages reached {stages}, return {e['return_mean']:.1f} | budget {b.get('env_steps', 0):,} env steps, "
            f"{b.get('updates', 0):,} updates, {wall} | reward: {r['reward_source']['label']} | {e['eval_s']:.0f} s")


def run(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        return _fail(f"--episodes {args.episodes}: must be >= 1")
    if args.video < 0:
        return _fail(f"--video {args.video}: must be >= 0")
    import torch  # noqa: PLC0415

    from robohorizon_nodes.data.atomic import atomic_write_text  # noqa: PLC0415
    from robohorizon_nodes.results.run_dirs import read_run  # noqa: PLC0415
    from robohorizon_nodes.results.run_eval import aggregate, evaluate_run, save_result  # noqa: PLC0415

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    try:
        for run_dir in args.run:           # every directory is checked before the first (slow) evaluation
            read_run(run_dir)
    except ValueError as exc:
        return _fail(str(exc))
    video_dir = args.video_dir or (Path(args.out).parent / "videos" if args.out else
                                   Path(args.results) / "videos" if args.results else Path("eval_videos"))
    say = (lambda line: None) if args.quiet else (lambda line: print(line, flush=True))
    records = []
    for run_dir in args.run:
        try:
            record = evaluate_run(run_dir, args.episodes, args.seed_base, video=args.video, video_dir=video_dir,
                                  agent=args.agent, printer=say)
        except ValueError as exc:
            return _fail(f"{run_dir}: {exc}")
        records.append(record)
        print(summary_line(record), flush=True)
        for note in record["notes"]:
            print(f"  note: {note}", flush=True)
        if args.results:
            save_result(record, args.results)
    rows = aggregate(records)
    for row in rows:
        std = f" ± {100 * row['success_std']:.1f}" if row["success_std"] is not None else ""
        per_run = ", ".join(f"{100 * r['success_rate']:.0f}%" for r in row["runs"])
        print(f"{row['task']} | {row['agent']}: success {100 * row['success_mean']:.1f}%{std} over {row['n']} "
              f"training seed(s) ({per_run})", flush=True)
        if row["duplicate_training_seeds"]:
            print(f"  warning: runs share training seed(s) {row['duplicate_training_seeds']}: not independent seeds",
                  flush=True)
    if args.out:
        out = {"format": OUT_FORMAT, "episodes": args.episodes, "seed_base": args.seed_base, "runs": records,
               "aggregate": rows}
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(Path(args.out), json.dumps(out, indent=1))
        print(f"wrote {args.out}")
    if args.results:
        from robohorizon_nodes.results.results_table import write_table  # noqa: PLC0415

        print(f"wrote {write_table(args.results)}")
    if args.plot:
        from robohorizon_nodes.results.results_plot import plot_success_curves  # noqa: PLC0415

        print(f"wrote {plot_success_curves(records, args.plot)}")
    if any(r["videos"] for r in records):
        print(f"videos: {', '.join(v for r in records for v in r['videos'])}")
    return 0
