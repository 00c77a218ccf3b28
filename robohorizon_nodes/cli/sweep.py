"""Train and evaluate a grid of agents x tasks x seeds for the results table (sequential or --parallel, resumable).

Example:
    robohorizon sweep --agents robohorizon,mv_mwm --tasks phone_on_base,stack_wine --seeds 3 --preset cpu \\
        --budget-minutes 20                      # 12 runs of 20 min each = 4 h on one process at a time

1. demos: --demos N scripted-expert demos per task into OUT/<task>/demos, once; every run of the task starts from
   its own copy, labelled by its own reward program (--demos 0: each agent's first seed makes its own).
2. training: each grid point is `robohorizon train --in-process --agent-config AGENT --task TASK --set seed=K`
   (--graph: the actor/learner graph, --actors N pairs, each graph in its own ROS domain) in
   OUT/<task>/<agent>/seed<K>/, --parallel P at a time under nice; log OUT/<task>/<agent>/seed<K>.train.log.
3. evaluation: as soon as a run finishes, in its slot: --episodes held-out seeds from --eval-seed-base
   (`robohorizon eval`'s evaluate_run; log seed<K>.eval.log) into RESULTS/<task>__<agent>__seed<K>.json.
4. at the end: RESULTS/TABLE.md and RESULTS/stages.png rebuilt (`robohorizon table --stages`).
Budget: --set steps=N (env steps: the same for every agent whatever the machine's load; --set
final_eval_episodes=0 skips the trainer's own final evaluation, since step 3 evaluates every run), and/or
--budget-minutes M (wall time; SIGINT: the run checkpoints and that checkpoint is evaluated). Resume: run the same
command again -- finished runs (their sweep.json) are skipped, interrupted ones continue (--resume), runs with a
result JSON are not evaluated again; a finished run recorded with other --set / --budget-minutes values is named and
kept, or with --extend trained on from its checkpoint (e.g. a larger steps=N) and evaluated again.
Stopping: Ctrl-C or SIGTERM stops now -- each running trainer gets one SIGINT, checkpoints and exits (its run is
resumed next time, not counted finished), evaluations are ended (redone next time); a second signal, or 300 s
without exit, SIGKILLs what is left. `kill -USR1 <sweep pid>` drains instead: the running runs (and their
evaluations) finish, nothing new starts -- for a session that has an hour left. Either way the table is rebuilt
from what is evaluated.
Agents: config/agents/*.yaml (train/variants.py).
Exit status: 0 every run finished and evaluated, 1 some run failed (the others are kept), 2 bad input, 130 stopped
on request.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--agents", required=True, help="comma-separated agent configs, e.g. robohorizon,mv_mwm")
    parser.add_argument("--tasks", required=True, help="comma-separated tasks (see `robohorizon tasks`)")
    parser.add_argument("--seeds", type=int, default=3, help="training seeds per cell (default 3; the paper 5)")
    parser.add_argument("--preset", default="cpu", help="train preset of every run (cpu, paper, tiny)")
    parser.add_argument("--budget-minutes", type=float, default=0.0, metavar="M",
                        help="wall-clock budget of each run (0 = the preset's full schedule)")
    parser.add_argument("--parallel", type=int, default=1, metavar="P", help="runs at once (default 1)")
    parser.add_argument("--graph", action="store_true",
                        help="train each run with the supervised actor/learner graph instead of --in-process (each "
                             "graph of a --parallel sweep in its own ROS domain, from 180 up)")
    parser.add_argument("--actors", type=int, default=1, metavar="N", help="actor pairs per graph (with --graph)")
    parser.add_argument("--demos", type=int, default=50, metavar="N",
                        help="expert demos per task shared by every run of it (default 50, MV-MWM's; 0: per agent)")
    parser.add_argument("--out", default="runs/sweep", metavar="DIR", help="root of the run directories")
    parser.add_argument("--results", default="benchmarks/results", metavar="DIR",
                        help="where the per-run result JSONs and TABLE.md go")
    parser.add_argument("--episodes", type=int, default=50, help="evaluation episodes per run (default 50)")
    parser.add_argument("--eval-seed-base", type=int, default=10_000, help="first evaluation seed (default 10000)")
    parser.add_argument("--extend", action="store_true",
                        help="reopen finished runs whose --set / --budget-minutes differ from this command's: they "
                             "resume from their checkpoint (e.g. a larger steps=N) and are evaluated again")
    parser.add_argument("--no-eval", action="store_true", help="train only")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a train override passed to every run (repeatable)")


def run(args: argparse.Namespace) -> int:
    from robohorizon_nodes.sim.tasks import TASKS  # noqa: PLC0415
    from robohorizon_nodes.results.sweep import Sweep, install_stop_handlers, plan_grid  # noqa: PLC0415
    from robohorizon_nodes.train.variants import load_variant  # noqa: PLC0415

    agents = [a for a in args.agents.split(",") if a]
    tasks = [t for t in args.tasks.split(",") if t]
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        print(f"robohorizon sweep: unknown task(s) {unknown}; known: {', '.join(TASKS)}", file=sys.stderr)
        return 2
    for agent in agents:
        load_variant(agent)                    # ConfigError (exit 2) for an unknown or broken agent config
    try:
        grid = plan_grid(agents, tasks, args.seeds, Path(args.out))
        sweep = Sweep(grid, args.preset, args.budget_minutes, args.parallel, Path(args.results),
                      tuple(x for item in args.set for x in ("--set", item)),
                      printer=lambda line: print(line, flush=True), demos=args.demos,
                      eval_episodes=0 if args.no_eval else args.episodes, eval_seed_base=args.eval_seed_base,
                      mode="graph" if args.graph else "in-process", actors=args.actors, extend=args.extend)
    except ValueError as exc:
        print(f"robohorizon sweep: {exc}", file=sys.stderr)
        return 2
    install_stop_handlers(sweep)
    sweep.train_all()
    failed = sweep.pending()
    if sweep.stopping == "now" or (sweep.stopping and failed):   # a drain that left nothing undone ends as usual
        from robohorizon_nodes.results.results_table import write_table  # noqa: PLC0415

        if not args.no_eval and Path(args.results).is_dir():
            print(f"[sweep] table (what is evaluated so far): {write_table(Path(args.results))}", flush=True)
        how = ("the running runs finished and were evaluated first" if sweep.stopping == "drain"
               else "running trainers checkpointed")
        print(f"robohorizon sweep: stopped on request ({how}); {len(failed)} run(s) not finished; run the same "
              "command again to go on", file=sys.stderr)
        return 130
    if not args.no_eval:
        from robohorizon_nodes.results.results_table import write_table  # noqa: PLC0415  (robohorizon eval's)
        from robohorizon_nodes.results.run_eval import evaluate_run  # noqa: PLC0415

        sweep.evaluate_all(evaluate_run, args.episodes, args.eval_seed_base)
        print(f"[sweep] table: {write_table(Path(args.results))}", flush=True)
        from robohorizon_nodes.results.results_table import load_results  # noqa: PLC0415
        from robohorizon_nodes.results.stage_plot import plot_stage_profiles  # noqa: PLC0415

        mine = [r for r in load_results(Path(args.results)) if r["task"] in tasks and r["agent"] in agents]
        if mine:
            print(f"[sweep] stages: {plot_stage_profiles(mine, Path(args.results) / 'stages.png')}", flush=True)
    if failed:
        print(f"robohorizon sweep: {len(failed)} run(s) did not finish: {', '.join(p.name for p in failed)}; "
              "run the same command again to resume them", file=sys.stderr)
        return 1
    return 0
