"""Env steps/s of the supervised graph with 1 actor vs the one-process loop, same settings, side by side in one run.

    python benchmarks/graph_overhead.py [--task phone_on_base] [--preset tiny] [--mae random:0] [--seconds 90]

Both are the real `robohorizon train` (subprocesses): `--in-process` (the one-process loop) and the default graph
mode (replay_node, learner_node, recorder_node, sim_node + reward_node + actor_node under supervisord), the same
task, train preset (so the same agent and replay presets and train ratio), encoder and demos (generated once by the
first run, labelled, reused by the second). Periodic evaluation is switched off in the in-process run
(eval_every huge) because the graph has none. Each run is measured from its first progress line with env steps > 0
for ``--seconds``: rate = growth of the env-step count / time between the first and the last progress line inside
the window (both print every ``log_every_s``, 2 s here). Then SIGINT stops it (the graph: stop_graph's logic).
A third run is the graph with ``--actors 2`` (two sim + reward + actor pairs) on the same demos.
For both graph runs the learner's own log lines (``updates U (+n in t s) ... waiting for data W% of the time``, one per
``log_every_s``) give its updates/s and the fraction of its time spent waiting for a batch it was allowed to train
on (time-weighted over the lines inside the window; the ratio limit of one update per ``train_ratio`` env steps is
not counted as waiting: that is the schedule, not the replay).
Prints a table, then one line of JSON: ratio (graph 1 actor / in-process env steps/s), two_actor_steps_per_s,
learner_updates_per_s and learner_wait_fraction (of the 2-actor graph; the 1-actor figures beside them), load averages.
Goals: ratio >= 0.9 (the graph may cost at most a tenth of the one-process loop's env steps/s) and
learner_wait_fraction <= 0.05 (the learner, not the way data reaches it, sets the pace).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROGRESS = {"in_process": re.compile(r"^\[rl\] env (\d+)/"), "graph": re.compile(r"^\[graph\] env (\d+)/")}
LEARNER_LOG = re.compile(r"\[INFO\] \[(?P<stamp>[0-9.]+)\] \[[^\]]*learner_node\]: updates (?P<updates>\d+) "
                         r"\(\+(?P<n>\d+) in (?P<t>[0-9.]+) s\), env steps (?P<env>\d+), .* waiting for data "
                         r"(?P<wait>\d+)% of the time")


def learner_figures(log_path: Path, since_wall_s: float) -> dict:
    """Updates/s and the time-weighted wait fraction from learner.log lines stamped after ``since_wall_s``."""
    rows = []
    if log_path.is_file():
        for line in log_path.read_text(errors="replace").splitlines():
            m = LEARNER_LOG.search(line)
            if m and float(m["stamp"]) >= since_wall_s:
                rows.append((float(m["t"]), int(m["n"]), int(m["wait"]) / 100.0))
    span = sum(t for t, _, _ in rows)
    if not rows or span <= 0:
        return {"learner_updates_per_s": None, "learner_wait_fraction": None, "learner_lines": len(rows)}
    return {"learner_updates_per_s": sum(n for _, n, _ in rows) / span,
            "learner_wait_fraction": sum(t * w for t, _, w in rows) / span, "learner_lines": len(rows)}


def measure(mode: str, cli_args: list[str], seconds: float, env: dict, startup_timeout_s: float = 600) -> dict:
    """Run `robohorizon train` in ``mode``; env steps/s over ``seconds`` after its first env step."""
    cmd = [sys.executable, "-m", "robohorizon_nodes.cli.main", "train", *cli_args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT)
    points: list[tuple[float, int]] = []
    lines: list[str] = []

    def read():
        for line in proc.stdout:
            lines.append(line)
            m = PROGRESS[mode].match(line)
            if m:
                points.append((time.monotonic(), int(m[1])))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + startup_timeout_s
        while not any(n > 0 for _, n in points):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{mode}: no env steps (exit {proc.poll()}):\n" + "".join(lines[-30:]))
            time.sleep(0.2)
        t_first = next(t for t, n in points if n > 0)
        wall_first = time.time() - (time.monotonic() - t_first)
        while time.monotonic() < t_first + seconds and proc.poll() is None:
            time.sleep(0.5)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=180)
        except subprocess.TimeoutExpired:
            proc.kill()
        reader.join(timeout=10)
    window = [(t, n) for t, n in points if t_first <= t <= t_first + seconds]
    (t0, n0), (t1, n1) = window[0], window[-1]
    return {"env_steps_per_s": (n1 - n0) / max(t1 - t0, 1e-9), "env_steps": n1 - n0, "window_s": t1 - t0,
            "wall_first": wall_first,
            "exit": proc.returncode, "last_line": next((s.strip() for s in reversed(lines)
                                                        if PROGRESS[mode].match(s)), "")}


def _round(value: float | None, digits: int) -> float | None:
    return None if value is None else round(value, digits)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="phone_on_base")
    parser.add_argument("--preset", default="tiny", help="train preset of both runs (tiny: seconds to start)")
    parser.add_argument("--mae", default="random:0", help="a pretraining run, or random:0 (same cost as cpu's)")
    parser.add_argument("--seconds", type=float, default=90.0, help="measurement window per mode")
    parser.add_argument("--keep", default=None, metavar="DIR", help="keep the two run dirs under DIR")
    args = parser.parse_args(argv)

    work = Path(args.keep or tempfile.mkdtemp(prefix="graph_overhead_"))
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    env.setdefault("ROS_DOMAIN_ID", "43")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    common = ["--task", args.task, "--preset", args.preset, "--mae", args.mae, "--steps", "100000000",
              "--set", "log_every_s=2", "--set", "eval_every=100000000"]
    load_before = os.getloadavg()
    try:
        inproc = measure("in_process", ["--in-process", *common, "--out", str(work / "in_process")], args.seconds,
                         env)
        demos = ["--demos", str(work / "in_process" / "demos")]
        graph = measure("graph", [*common, *demos, "--out", str(work / "graph")], args.seconds, env)
        graph.update(learner_figures(work / "graph" / "logs" / "learner.log", graph["wall_first"]))
        graph2 = measure("graph", [*common, *demos, "--actors", "2", "--out", str(work / "graph2")], args.seconds,
                         env)
        graph2.update(learner_figures(work / "graph2" / "logs" / "learner.log", graph2["wall_first"]))
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    load_after = os.getloadavg()
    ratio = graph["env_steps_per_s"] / max(inproc["env_steps_per_s"], 1e-9)
    print(f"{'mode':<12} {'env steps/s':>12} {'env steps':>10} {'window s':>9}  last progress line")
    for name, r in (("in-process", inproc), ("graph 1 act", graph), ("graph 2 act", graph2)):
        print(f"{name:<12} {r['env_steps_per_s']:>12.1f} {r['env_steps']:>10d} {r['window_s']:>9.1f}  {r['last_line']}")
    for name, r in (("graph 1 act", graph), ("graph 2 act", graph2)):
        ups, wait = r["learner_updates_per_s"], r["learner_wait_fraction"]
        print(f"{name}: learner " + ("no log line in the window" if ups is None else
                                     f"{ups:.3f} updates/s, waiting for data {100 * wait:.1f}% of its time "
                                     f"({r['learner_lines']} log lines; goal <= 5%)"))
    print(f"ratio graph / in-process: {ratio:.2f} (goal >= 0.9); load average 1 min {load_before[0]:.1f} before, "
          f"{load_after[0]:.1f} after ({os.cpu_count()} cores)")
    print(json.dumps({"graph_env_steps_per_s": round(graph["env_steps_per_s"], 2),
                      "in_process_env_steps_per_s": round(inproc["env_steps_per_s"], 2), "ratio": round(ratio, 3),
                      "two_actor_steps_per_s": round(graph2["env_steps_per_s"], 2),
                      "learner_updates_per_s": _round(graph2["learner_updates_per_s"], 3),
                      "learner_wait_fraction": _round(graph2["learner_wait_fraction"], 3),
                      "one_actor_learner_updates_per_s": _round(graph["learner_updates_per_s"], 3),
                      "one_actor_learner_wait_fraction": _round(graph["learner_wait_fraction"], 3),
                      "task": args.task, "preset": args.preset, "mae": args.mae, "window_s": args.seconds,
                      "load_avg_1m_before": round(load_before[0], 2), "load_avg_1m_after": round(load_after[0], 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
