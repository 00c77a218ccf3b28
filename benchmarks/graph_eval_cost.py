"""CPU cost of the graph's eval pair (train.graph_eval: sim_eval + reward_eval + actor_eval, graph/eval_rounds.py).

    nice -n 15 python benchmarks/graph_eval_cost.py [--seconds 120] [--preset tiny] [--episode-steps 40]

Two supervised graphs (launcher ``start`` = start_graph.sh, 1 training pair, the test-only random:0 MAE, the same
generated demos), each measured for ``--seconds`` after a warm-up:
1. ``rounds``: eval_every 40 env steps, 2 episodes a round -- the eval actor is never idle, so its pair's CPU per
   eval env step is measured next to the training pair's CPU per training env step;
2. ``idle``: eval_every 10**9 -- no round is ever due: the eval pair's CPU per second while it waits (from the
   eval actor's "ready" line on, whatever the training pair is doing meanwhile).
CPU = utime + stime of each program's process tree (/proc), env steps from the actors' episode lines. From those,
the share of CPU the eval pair adds at a preset's schedule: (eval_episodes x episode steps / eval_every) x
(eval cost per step / training-pair cost per step) of the training pairs' CPU, plus the idle cost. Prints a table,
then one line of JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from robohorizon_nodes.graph import launcher  # noqa: E402
from robohorizon_nodes.graph.progress import EPISODE_LINE  # noqa: E402

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")
PAIR = {"train": ("sim_0", "reward_0", "actor_0"), "eval": ("sim_eval", "reward_eval", "actor_eval")}


def tree_cpu_s(pid: int) -> float:
    """utime + stime of ``pid`` and every descendant (seconds)."""
    stats = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            stats[int(entry)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) * TICK_S)
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        total += stats.get(p, (0, 0.0))[1]
        todo += [c for c, (ppid, _) in stats.items() if ppid == p]
    return total


def sample(run: Path) -> dict:
    pids = {n: s["pid"] for n, s in launcher.program_states(run).items()}
    cpu = {n: tree_cpu_s(pid) for n, pid in pids.items()}
    steps = {}
    for actor in ("actor_0", "actor_eval"):
        log = run / "logs" / f"{actor}.log"
        text = log.read_text(errors="replace") if log.exists() else ""
        steps[actor] = sum(int(m["steps"]) for m in EPISODE_LINE.finditer(text))
    return {"t": time.monotonic(), "cpu": cpu, "steps": steps, "pids": pids}


def measure(run: Path, argv: list[str], seconds: float, warm, timeout_s: float = 900) -> dict:
    if launcher.main(["start", "--run", str(run), *argv]) != 0:
        raise RuntimeError(f"graph did not start; logs in {run / 'logs'}")
    try:
        deadline = time.monotonic() + timeout_s
        while not warm(run):
            if time.monotonic() > deadline:
                raise RuntimeError(f"no warm-up within {timeout_s} s; logs in {run / 'logs'}")
            time.sleep(1.0)
        a = sample(run)
        time.sleep(seconds)
        b = sample(run)
    finally:
        launcher.stop(run)
    if a["pids"] != b["pids"]:
        raise RuntimeError(f"a program restarted during the window: {a['pids']} -> {b['pids']}")
    dt = b["t"] - a["t"]
    cpu = {n: b["cpu"][n] - a["cpu"][n] for n in b["cpu"]}
    steps = {k: b["steps"][k] - a["steps"][k] for k in b["steps"]}
    pair_cpu = {k: sum(cpu.get(n, 0.0) for n in names) for k, names in PAIR.items()}
    return {"window_s": round(dt, 1), "cpu_s": {n: round(v, 2) for n, v in cpu.items()}, "steps": steps,
            "pair_cpu_s": {k: round(v, 2) for k, v in pair_cpu.items()}}


def eval_ready(run: Path) -> bool:
    """The eval actor is up and waiting (its first reset is never due here): measure from then on."""
    log = run / "logs" / "actor_eval.log"
    return log.exists() and "ready: mode=eval" in log.read_text(errors="replace")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="phone_on_base")
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--episode-steps", type=int, default=40, help="max_episode_steps of both pairs")
    ap.add_argument("--run-root", default=None, help="where the two run dirs go (default: a temp dir)")
    args = ap.parse_args(argv)
    root = Path(args.run_root or tempfile.mkdtemp(prefix="graph_eval_cost_"))
    common = ["--task", args.task, "--preset", args.preset, "--actors", "1", "--mae", "random:0",
              "--set", "graph_eval=true", "--set", f"max_episode_steps={args.episode_steps}", "--param",
              "replay:stats_period_s:=0.0"]
    rounds = measure(root / "rounds", common + ["--set", "eval_every=40", "--set", "eval_episodes=2"], args.seconds,
                     warm=lambda run: (run / "eval" / "metrics.jsonl").is_file())
    print("rounds", json.dumps(rounds), flush=True)
    demos = ["--demos", str(root / "rounds" / "demos")]
    idle = measure(root / "idle", common + demos + ["--set", "eval_every=1000000000"], args.seconds, warm=eval_ready)
    train_per_step = rounds["pair_cpu_s"]["train"] / max(rounds["steps"]["actor_0"], 1)
    eval_per_step = rounds["pair_cpu_s"]["eval"] / max(rounds["steps"]["actor_eval"], 1)
    idle_cpu_per_s = idle["pair_cpu_s"]["eval"] / idle["window_s"]
    train_idle_cpu_per_s = idle["pair_cpu_s"]["train"] / idle["window_s"]
    for name, r in (("rounds", rounds), ("idle", idle)):
        print(f"{name:7s} {r['window_s']:6.1f} s  train pair {r['pair_cpu_s']['train']:6.1f} cpu-s "
              f"{r['steps']['actor_0']:5d} steps | eval pair {r['pair_cpu_s']['eval']:6.1f} cpu-s "
              f"{r['steps']['actor_eval']:5d} steps | "
              + " ".join(f"{n} {v:.1f}" for n, v in sorted(r["cpu_s"].items())))
    result = {"preset": args.preset, "episode_steps": args.episode_steps, "seconds": args.seconds,
              "train_pair_cpu_ms_per_step": round(1e3 * train_per_step, 1),
              "eval_pair_cpu_ms_per_step": round(1e3 * eval_per_step, 1),
              "eval_over_train_per_step": round(eval_per_step / train_per_step, 3),
              "eval_pair_idle_cpu_fraction": round(idle_cpu_per_s, 4),
              "train_pair_cpu_fraction_meanwhile": round(train_idle_cpu_per_s, 3),
              "rounds": rounds, "idle": idle, "load_avg_1m": os.getloadavg()[0], "run_root": str(root)}
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
