"""`robohorizon train`'s default mode: run the supervised actor/learner graph on the prepared inputs, show progress.

    code = run_graph(args, cfg, out, mae, demos)   # after cli/train.py's phase 0 (demos, reward program, MAE)

Starts the graph with graph/launcher.py's ``start`` (what ``launch_scripts/start_graph.sh`` runs: supervisord, one
log per node, the run record) on the run directory ``out`` itself, then prints a progress line every
``log_every_s`` from the nodes' log lines (graph/progress.py; no rclpy here), and a ``[graph] nodes`` line whenever
the set of nodes that serve changes (graph/readiness.py: RUNNING is not yet serving), until the actors' env steps reach
``steps`` or SIGINT/SIGTERM, and then stops the graph with ``launcher.stop`` (stop_graph.sh's logic: supervisord
SIGINTs every node, so the learner checkpoints and the actors keep their spools; then any process left with the
run's marker is killed). The run is resumable: ``--resume`` starts the graph again on the same directory.
Periodic evaluation only with ``--set graph_eval=true`` (the eval pair, graph/eval_rounds.py): each new record
is printed as it lands and drawn into ``out/eval/curve.png``; no final evaluation (``eval.json``) in this mode:
``robohorizon eval --run DIR`` evaluates the learner's checkpoint afterwards.
"""

from __future__ import annotations

import sys
import time
import xmlrpc.client
from collections import deque
from pathlib import Path


def _say(message: str) -> None:
    print(message, flush=True)


def launcher_argv(args, out: Path, mae: Path | str, demos: Path) -> list[str]:
    """The ``start_graph.sh`` arguments equivalent to this ``robohorizon train`` call."""
    argv = ["start", "--task", args.task, "--preset", args.preset, "--actors", str(args.actors), "--run", str(out),
            "--mae", str(mae), "--demos", str(demos), "--seed", str(args.seed)]
    for item in args.set:
        argv += ["--set", item]
    if getattr(args, "agent_config", None):
        argv += ["--agent-config", str(args.agent_config)]
    for item in getattr(args, "agent_set", None) or ():
        argv += ["--agent-set", item]
    for item in args.param:
        argv += ["--param", item]
    return argv


def run_graph(args, cfg, out: Path, mae: Path | str, demos: Path, stop_flag) -> int:
    """Start the graph, report progress until ``cfg.steps`` env steps or ``stop_flag()``, stop it. Exit status:
    0 target reached, 130 interrupted (resumable), 1 the graph did not start or died, 2 one is already running."""
    from robohorizon_nodes.graph import launcher  # noqa: PLC0415
    from robohorizon_nodes.graph.progress import GraphProgress  # noqa: PLC0415

    out = out.absolute()
    if launcher.supervisord_pid(out):
        print(f"robohorizon train: a graph is already running in {out} (stop_graph.sh --run {out})", file=sys.stderr)
        return 2
    argv = launcher_argv(args, out, mae, demos)
    _say(f"[graph] starting {args.actors} actor pair(s) + replay + learner + recorder under supervisord in {out} "
         f"(= start_graph.sh {' '.join(argv[1:])}); node logs in {out / 'logs'}")
    progress = GraphProgress(out)
    try:
        with stop_flag as stop:
            code = launcher.main(argv)
            if code != 0:
                print(f"robohorizon train: the graph did not start (exit {code}); see {out / 'logs'}", file=sys.stderr)
                return 1
            return _follow(out, cfg, progress, stop, launcher)
    finally:
        launcher.stop(out)


RATE_WINDOW_S = 30.0   # our choice: rates over the last 30 s (the learner logs every 10 s, episodes end in bursts)


def _follow(out: Path, cfg, progress, stop, launcher) -> int:
    from robohorizon_nodes.graph.progress import EVAL_RECORDS, format_eval, format_progress  # noqa: PLC0415
    from robohorizon_nodes.train.metrics import plot_curve  # noqa: PLC0415

    from robohorizon_nodes.graph.readiness import NodeReadiness, format_readiness  # noqa: PLC0415

    evals_shown, nodes = 0, NodeReadiness(out / "logs")
    nodes_said = ""
    samples = deque([(time.monotonic(), progress.poll().env_steps, progress.snapshot.learner.updates)])
    _say(f"[graph] running; {progress.snapshot.env_steps} env steps so far, target {cfg.steps}; Ctrl-C stops the "
         f"graph and leaves a run that --resume continues")
    while True:
        deadline = time.monotonic() + cfg.log_every_s
        while time.monotonic() < deadline and not stop():
            time.sleep(min(0.2, cfg.log_every_s))
        snap = progress.poll()
        now = time.monotonic()
        samples.append((now, snap.env_steps, snap.learner.updates))
        while len(samples) > 2 and now - samples[1][0] >= RATE_WINDOW_S:
            samples.popleft()
        t0, env0, upd0 = samples[0]
        dt = max(now - t0, 1e-9)
        _say(format_progress(snap, cfg.steps, (snap.env_steps - env0) / dt, (snap.learner.updates - upd0) / dt))
        try:
            said = format_readiness(nodes.poll(launcher.program_states(out)))
        except (OSError, xmlrpc.client.Fault):   # supervisord gone: the check below says so
            said = nodes_said
        if said != nodes_said:                    # RUNNING is not serving: say which nodes do, when that changes
            _say(f"[graph] nodes {said}")
            nodes_said = said
        for row in snap.evals[evals_shown:]:
            _say(format_eval(row))
        if len(snap.evals) > evals_shown:
            evals_shown = len(snap.evals)
            plot_curve(out / EVAL_RECORDS, out / "eval" / "curve.png", title=f"{out.name}: graph evaluations")
        if stop():
            print(f"robohorizon train: stopping the graph at {snap.env_steps} env steps, {snap.learner.updates} "
                  f"updates; continue with --resume --out {out}", file=sys.stderr, flush=True)
            return 130
        if snap.env_steps >= cfg.steps:
            _say(f"[done] {snap.env_steps} env steps >= {cfg.steps}: stopping the graph")
            return 0
        if launcher.supervisord_pid(out) is None:
            print(f"robohorizon train: the graph's supervisord in {out} is gone; see {out / 'logs'}", file=sys.stderr)
            return 1
