"""Where a trained run's failed evaluation episodes end: per furthest stage, whether the object was never grasped,
dropped, or still held at the step limit, how far the next stage's pair ended apart, and how the arm moved over
its last actions (cm a step, and net cm a step: back and forth when much smaller) (robohorizon_nodes/results/failure_modes.py reads the episodes' privileged task state; the policy never sees
it). The same held-out seeds and eval mode as `robohorizon eval`.

Run:  python benchmarks/failure_modes.py RUN_DIR [RUN_DIR ...] [--episodes 50] [--seed-base 10000] [--tail 30]
      [--out FILE]
Prints a table per run and one over all runs; last line: JSON {runs, episodes, seed_base, rows (all runs), per_run}.
--out writes every episode's summary as well. Cost: one evaluation per run (50 phone_on_base episodes: ~4 min on
the 2-core machine, more beside other runs).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def _cm(value) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def table(rows: list[dict]) -> str:
    lines = ["stage  mode             count  share  reach pair       end cm  min cm  cm/step  net cm/step  toggles"]
    for r in rows:
        pair = "-" if r["reach_pair"] is None else "-".join(r["reach_pair"])
        motion = "-" if r["motion_end"] is None else f"{100 * r['motion_end']:.2f}"
        net = "-" if r["net_motion_end"] is None else f"{100 * r['net_motion_end']:.2f}"
        toggles = "-" if r["gripper_toggles"] is None else f"{r['gripper_toggles']:.1f}"
        lines.append(f"{r['furthest_stage']:>5}  {r['mode']:<15}  {r['count']:>5}  {r['share']:>5.0%}  {pair:<15}  "
                     f"{_cm(r['reach_end_m']):>6}  {_cm(r['reach_min_m']):>6}  {motion:>7}  {net:>11}  {toggles:>7}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="training runs (either kind)")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed-base", type=int, default=10_000)
    ap.add_argument("--tail", type=int, default=30, help="the last N actions motion_end averages")
    ap.add_argument("--out", help="JSON with every episode's summary")
    a = ap.parse_args(argv)
    if a.episodes < 1 or a.tail < 1:
        ap.error("--episodes and --tail must be >= 1")

    from robohorizon_nodes.results.failure_modes import episode_mode, summarize_modes
    from robohorizon_nodes.results.run_dirs import RunDirError
    from robohorizon_nodes.results.run_eval import evaluate_run
    from robohorizon_nodes.sim.tasks import task_class

    per_run, everything = {}, []
    for run_dir in a.run_dirs:
        modes: list[dict] = []
        t0 = time.monotonic()

        def seen(i, episode, modes=modes):
            stages = task_class(episode.task).spec.stages
            modes.append(episode_mode(episode, stages, tail=a.tail))
            m = modes[-1]
            print(f"  {i + 1}/{a.episodes} seed {m['seed']}: {m['mode']} (stage {m['furthest_stage']}, "
                  f"{m['steps']} steps)", flush=True)

        try:
            result = evaluate_run(run_dir, episodes=a.episodes, seed_base=a.seed_base, on_episode=seen)
        except (RunDirError, ValueError) as e:
            print(f"failure_modes: {run_dir}: {e}", file=sys.stderr)
            return 2
        rows = summarize_modes(modes)
        print(f"\n{run_dir}: success {result['success_rate']:.0%} over {a.episodes} seeds from {a.seed_base} "
              f"({time.monotonic() - t0:.0f} s)\n{table(rows)}\n", flush=True)
        per_run[str(run_dir)] = {"success_rate": result["success_rate"], "rows": rows, "episodes": modes}
        everything += modes
    rows = summarize_modes(everything)
    if len(a.run_dirs) > 1:
        print(f"all {len(a.run_dirs)} runs, {len(everything)} episodes\n{table(rows)}\n")
    if a.out:
        Path(a.out).write_text(json.dumps({"per_run": per_run, "rows": rows}, indent=1))
    slim = {k: {"success_rate": v["success_rate"], "rows": v["rows"]} for k, v in per_run.items()}
    print(json.dumps({"runs": list(a.run_dirs), "episodes": a.episodes, "seed_base": a.seed_base, "tail": a.tail,
                      "rows": rows, "per_run": slim}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
