"""Train the world-model agent on one task: the supervised actor/learner graph (default) or one process.

Example:
    robohorizon train --task phone_on_base --preset cpu --mae runs/pob/kmv_mae --demos runs/pob/demos \\
        --out runs/pob/train --steps 20000                        # the graph, 1 actor pair
    robohorizon train ... --out runs/pob/train --actors 2          # the graph, 2 actor pairs
    robohorizon train ... --out runs/pob/train --resume            # continue after Ctrl-C or a crash
    robohorizon train ... --in-process --out runs/pob/inproc       # the one-process loop
    robohorizon train ... --in-process --agent bc --out runs/pob/bc   # the BC-alone baseline, same features
    robohorizon train --task phone_on_base --in-process --agent-config mv_mwm --out runs/pob/mv_mwm   # a baseline

Agent configs (--agent-config, config/agents/*.yaml, train/variants.py): the rows of the paper's table as
per-section overrides over the presets: robohorizon (full), robohorizon_wo_llm (manual rewards),
robohorizon_wo_key (MV-MAE on fixed clips, fixed imagination horizon), mv_mwm (wo_key + manual rewards), mwm
(single-view MAE), tcn_wm (time-contrastive encoder), clip_wm / mae_wm (a frozen local checkpoint given with
--agent-set sense.pretrained_checkpoint=PATH; refused without one: the weights cannot be downloaded here). The
graph mode passes the recognize / agent / replay overrides to its nodes; the representation is made first (phase 0).

Two modes, the same inputs (phase 0 below) and the same settings:
  graph (default): starts the supervised graph (replay_node, learner_node, recorder_node, and per actor pair a
     sim_node + reward_node + actor_node) with graph/launcher.py, the code behind launch_scripts/start_graph.sh, on
     DIR itself (DIR/logs/<node>.log, DIR/supervisord.conf, config.yaml, versions.json, replay/, learner/,
     actors/, recording/). Progress comes from the nodes' log lines (graph/progress.py). It runs until the actors
     have taken --steps env steps, then stops the graph; Ctrl-C stops it too (stop_graph.sh's logic: every node
     gets SIGINT, the learner checkpoints, actors keep unacknowledged chunks in their spools) and --resume starts
     the graph again on DIR. No periodic/final evaluation in this mode: `robohorizon eval --run DIR` evaluates it.
  --in-process: the one-process loop, phases 1-3 below, everything in this process (no ROS).

Phases:
  0. inputs (both modes): demos from --demos (else `num_demos` scripted-expert demos into DIR/demos); the frozen KMV-MAE from
     --mae (else `pretrain` runs first into DIR/kmv_mae; DIR/tcn or DIR/pretrained for those agent configs); the
     gated reward program (the offline plan compiler -- or the agent config's reward_variant: its stepwise part,
     the hand-written or the sparse program -- gated on the demos; kept in DIR/reward_program.py); the demos, labelled by it, into the replay's demo pool
     (DIR/replay: features of the front view and its augmented copies cached once per frame; with agent.mae_online,
     the paper preset's, the replay serves the stored frames instead and the learner keeps training the KMV-MAE; in
     the graph the learner asks for each frame batch in parts under replay.max_message_bytes).
  1. demo-only pretraining: `pretrain_updates` agent updates on demo batches (MV-MWM: 1,000; cpu preset: fewer).
  2. RL: env steps with exploration, one agent update per `train_ratio` env steps (MV-MWM: 16); online episodes
     go into the replay's online pool; an evaluation every `eval_every` env steps (`eval_episodes` episodes).
     --agent bc skips this phase: `bc_updates` BC updates on the demo pool, evaluated every `bc_eval_every_updates`.
  3. final evaluation: `final_eval_episodes` (>= 50) episodes on held-out seeds `eval_seed_base`+i (demos use
     0..N-1), the actor's mean action, success = any step succeeds; and the furthest stage of each episode
     (0: none, and no eval.json -- for callers that run `robohorizon eval` on the checkpoint, as run.sh does).
Settings: config/train.yaml (presets cpu, paper, tiny; --set key=value overrides); the agent uses the `agent`
section's preset `agent_preset`, the replay the `replay` section's `replay_preset`. --set 'policy_views=[front,
wrist]' (frozen encoder only; in the graph the replay and actor nodes carry it) has the policy and world model read
the wrist camera's tokens beside the front's (the paper reads the front alone; measured per task in docs/train.md).

Outputs in DIR (--in-process): metrics.jsonl (episode / progress / eval records), tb/ (TensorBoard scalars), curve.png (return and
success vs env steps), eval.json (the final evaluation, per episode), checkpoint/learner.pt + loop_state.json
(every `checkpoint_every` updates and on SIGINT/SIGTERM: Ctrl-C leaves a run that --resume continues), replay/.
A progress line every `log_every_s` seconds: env steps, updates, return and success of the last 10 episodes,
updates/s and env steps/s (in-process: with the cost of each call; graph: plus the policy version each actor runs
and the fraction of time the learner waited for data). Exit status: 0 done, 130 interrupted (resumable), 2 bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys
import time
from pathlib import Path

from robohorizon_nodes.device_spec import DEVICE_HELP


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, metavar="T", help="task name (see `robohorizon tasks`)")
    parser.add_argument("--preset", default="cpu", help="config/train.yaml preset: cpu, paper, tiny (tests)")
    parser.add_argument("--steps", type=int, default=None, metavar="N", help="total env steps (default: preset's)")
    parser.add_argument("--out", default=None, metavar="DIR", help="run directory (default runs/<task>/train_<agent>)")
    parser.add_argument("--resume", action="store_true", help="continue the run in DIR (counters, learner, replay)")
    parser.add_argument("--mae", default=None, metavar="RUN_DIR",
                        help="a `robohorizon pretrain` run (its checkpoint.pt); default: pretrain into DIR/kmv_mae")
    parser.add_argument("--demos", default=None, metavar="DIR",
                        help="episode store of expert demos (`robohorizon demos`); default: generate into DIR/demos")
    parser.add_argument("--agent", choices=("dreamer", "bc"), default="dreamer",
                        help="dreamer = world model + actor-critic + BC (default); bc = the BC-alone baseline")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a train config value, e.g. --set eval_episodes=10 (repeatable)")
    parser.add_argument("--device", default=None, metavar="D",
                        help=f"the learner's device: {DEVICE_HELP}; the same as --set device=D (default auto); "
                             "actors and evaluation act on the CPU")
    parser.add_argument("--agent-config", default=None, metavar="NAME|FILE",
                        help="an agent variant of the results table: config/agents/<NAME>.yaml (robohorizon, "
                             "robohorizon_wo_llm, robohorizon_wo_key, mv_mwm, mwm, tcn_wm, clip_wm, mae_wm) or a "
                             "YAML file; its per-section overrides go over every preset (default: robohorizon)")
    parser.add_argument("--agent-set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one field of the agent config, e.g. sense.pretrained_checkpoint=/m/clip.pt")
    parser.add_argument("--in-process", action="store_true",
                        help="the one-process loop (with evaluations) instead of the supervised graph")
    parser.add_argument("--actors", type=int, default=1, metavar="N", help="graph mode: actor pairs (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="graph mode: base seed of the nodes (start_graph.sh's)")
    parser.add_argument("--param", action="append", default=[], metavar="ROLE:NAME:=VALUE",
                        help="graph mode: extra ROS parameter for every node of ROLE (start_graph.sh's --param)")


def _fail(message: str) -> int:
    print(f"robohorizon train: {message}", file=sys.stderr)
    return 2


def _say(message: str) -> None:
    print(message, flush=True)


class _StopFlag:
    """SIGINT / SIGTERM set the flag; the loop checkpoints at its next call boundary. A second signal aborts."""

    def __init__(self):
        self.stopped = False
        self._previous = {}

    def __call__(self) -> bool:
        return self.stopped

    def _handle(self, signum, frame):
        if self.stopped:
            raise KeyboardInterrupt
        self.stopped = True
        print(f"robohorizon train: {signal.Signals(signum).name}: checkpointing, then exiting (again to abort)",
              file=sys.stderr, flush=True)

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def _prepare_dir(out: Path, resume: bool, agent: str, task: str, mode: str, variant: str = "robohorizon") -> dict | None:
    """The run's saved inputs on --resume; refuses to clobber a non-empty DIR without it (ValueError)."""
    saved = out / "run.json"
    if resume and saved.is_file():
        run = json.loads(saved.read_text())
        if run["agent"] != agent or run["task"] != task:
            raise ValueError(f"{out} is a {run['agent']} run of {run['task']}; got --agent {agent} --task {task}")
        ran = run.get("agent_config", {}).get("name", "robohorizon")
        if ran != variant:
            raise ValueError(f"{out} is a run of agent config {ran}; got --agent-config {variant}")
        if run.get("mode", "in-process") != mode:     # runs from before the graph mode are in-process ones
            raise ValueError(f"{out} is a {run.get('mode', 'in-process')} run; resume it in that mode "
                             f"({'without' if mode == 'in-process' else 'with'} --in-process)")
        return run
    if out.exists() and any(out.iterdir()) and not resume:
        raise ValueError(f"{out} is not empty; pass --resume to continue it or choose another --out")
    if resume:
        print(f"robohorizon train: nothing to resume in {out}; starting fresh", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    return None


def _pretrain_mae(cfg, task: str, demos_dir: Path, out: Path, variant) -> Path:
    from robohorizon_nodes.sense.representation import make_representation  # noqa: PLC0415

    sense_cfg = variant.section("sense", preset=cfg.mae_preset,
                                overrides={"steps": cfg.mae_steps, "threads": cfg.threads})
    kind = sense_cfg.representation
    mae_dir = out / kind
    what = {"kmv_mae": f"pretraining {sense_cfg.masking} / {sense_cfg.segments} MAE",
            "tcn": "training the time-contrastive encoder", "pretrained": "checking the frozen encoder"}[kind]
    _say(f"[{kind}] {what} ({cfg.mae_preset} preset, {cfg.mae_steps} steps) into {mae_dir}")
    return make_representation(sense_cfg, [str(demos_dir)], [task], mae_dir, printer=_say)


def _mae_resolution(cfg, mae: str | None, variant) -> int:
    """Image size the demos and the env must have: the given MAE's, else the one ``pretrain`` will train."""
    if mae:
        from robohorizon_nodes.sense.front_encoder import FrontEncoder  # noqa: PLC0415

        return FrontEncoder.from_spec(mae).resolution
    return variant.section("sense", preset=cfg.mae_preset).resolution


def run(args: argparse.Namespace) -> int:
    from robohorizon_nodes.config import load_section, parse_override  # noqa: PLC0415
    from robohorizon_nodes.sense.front_encoder import RANDOM_PREFIX  # noqa: PLC0415
    from robohorizon_nodes.sim.tasks import TASKS  # noqa: PLC0415

    if args.task not in TASKS:
        return _fail(f"unknown task {args.task!r}; known: {', '.join(TASKS)}")
    from robohorizon_nodes.train.variants import load_variant  # noqa: PLC0415

    variant = load_variant(args.agent_config, args.agent_set)     # ConfigError -> exit 2 in cli.main
    if args.device is not None:      # one spelling for both modes: graph mode hands --set on to its nodes
        args.set = [*args.set, f"device={args.device}"]
    overrides = dict(parse_override(s) for s in args.set)
    if args.steps is not None:
        overrides["steps"] = args.steps
    cfg = variant.section("train", preset=args.preset, overrides=overrides)   # ConfigError -> exit 2 in cli.main
    from robohorizon_nodes.torch_device import resolve_device  # noqa: PLC0415

    try:                     # before the demos and the encoder: a CUDA that is not there fails in a second
        resolve_device(cfg.device)
    except ValueError as exc:
        return _fail(str(exc))
    mode = "in-process" if args.in_process else "graph"
    if mode == "graph" and args.agent != "dreamer":
        return _fail(f"--agent {args.agent}: the graph trains the dreamer agent only; add --in-process")
    if mode == "graph":
        refusal = _graph_refusal(variant, cfg)
        if refusal:
            return _fail(refusal)
    if args.actors < 1:
        return _fail(f"--actors {args.actors}: must be >= 1")
    out = Path(args.out or f"runs/{args.task}/train_{args.agent}")
    try:
        saved = _prepare_dir(out, args.resume, args.agent, args.task, mode, variant.name)
    except ValueError as exc:
        return _fail(str(exc))
    mae = args.mae or (saved or {}).get("mae")
    demos = args.demos or (saved or {}).get("demos")
    if mae and not mae.startswith(RANDOM_PREFIX) and not (Path(mae) / "checkpoint.pt").is_file():
        return _fail(f"--mae {mae}: no checkpoint.pt (a `robohorizon pretrain` run directory)")
    if demos and not (Path(demos) / "meta" / "info.json").is_file():
        return _fail(f"--demos {demos}: not an episode store (no meta/info.json)")
    if not mae and variant.section("sense", preset=cfg.mae_preset).representation == "pretrained":
        from robohorizon_nodes.sense.pretrained_encoder import load_pretrained_encoder  # noqa: PLC0415

        try:      # before demos and rewards are made: without local weights the run cannot start (clip_wm, mae_wm)
            load_pretrained_encoder(variant.section("sense", preset=cfg.mae_preset))
        except ValueError as exc:
            return _fail(f"--agent-config {variant.name}: {exc}")

    import torch  # noqa: PLC0415

    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    from robohorizon_nodes.train import demos as demo_io  # noqa: PLC0415

    t_start = time.monotonic()
    from robohorizon_nodes.recognize.label import RewardProgramError  # noqa: PLC0415
    from robohorizon_nodes.train.rewards import run_reward_program  # noqa: PLC0415

    generated = not demos
    if generated:
        demos = out / "demos"
        if not (demos / "meta" / "info.json").is_file() or not demo_io.load_demo_store(demos, args.task, False):
            res = _mae_resolution(cfg, mae, variant)
            _say(f"[demos] generating {cfg.num_demos} expert demos of {args.task} at {res} px into {demos}")
            demo_io.generate_demos(args.task, cfg.num_demos, demos, res, printer=_say)
    try:
        demo_states = demo_io.load_demo_store(demos, args.task, with_images=False)
        program = run_reward_program(args.task, demo_states, out, variant.section("recognize"))
    except RewardProgramError as exc:
        print(f"robohorizon train: {exc}", file=sys.stderr)
        return 1
    except ValueError as exc:
        return _fail(str(exc))
    if generated and any(ep.reward_labels is None for ep in demo_states):
        demo_io.label_store(demos, args.task, program, variant.section("recognize"))   # pretraining reads them
    if not mae:
        try:
            mae = _pretrain_mae(cfg, args.task, Path(demos), out, variant)
        except ValueError as exc:      # e.g. a --demos store without reward labels (`robohorizon reward`)
            return _fail(str(exc))
    run_info = {"task": args.task, "agent": args.agent, "preset": args.preset, "mae": str(mae), "demos": str(demos),
                "mode": mode, "config": dataclasses.asdict(cfg), "agent_config": variant.to_json(),
                "reward_variant": variant.section("recognize").reward_variant}
    if saved is None:
        (out / "run.json").write_text(json.dumps(run_info, indent=1))
    if mode == "graph":
        from robohorizon_nodes.cli.train_graph import run_graph  # noqa: PLC0415

        if saved is not None:
            _record_resume(out, saved, run_info)
        _say(f"[start] graph on {args.task}: setup {time.monotonic() - t_start:.0f} s")
        mae_arg = mae if str(mae).startswith(RANDOM_PREFIX) else Path(mae).absolute()
        return run_graph(args, cfg, out, mae_arg, Path(demos).absolute(), _StopFlag())
    try:
        return _train(args, cfg, out, Path(mae), Path(demos), program, t_start, variant, saved, run_info)
    except ValueError as exc:
        return _fail(str(exc))


def _graph_refusal(variant, cfg) -> str | None:
    """Why the graph could not train this agent, or None; checked before any node starts. agent.mae_online: the
    learner publishes a front-camera encoder, and the replay ships frames (the paper preset's 48 x 50 four-view
    96 px batch is ~330 MB) which the learner asks for in parts under replay.max_message_bytes
    (graph/split_sampler.py), so only a single sequence over the cap cannot be sent."""
    from robohorizon_nodes.data.episode import check_online_encoder_views  # noqa: PLC0415
    from robohorizon_nodes.data.replay_config import sample_parts  # noqa: PLC0415

    agent = variant.section("agent", preset=cfg.agent_preset)
    try:
        check_online_encoder_views(cfg.policy_views, agent.mae_online)
    except ValueError as exc:
        return str(exc)
    if not agent.mae_online:
        return None
    replay = variant.section("replay", preset=cfg.replay_preset)
    try:
        sample_parts(replay, agent.batch_size, agent.seq_len, None, serve_frames=True, serve_proprio=agent.proprio)
    except ValueError as exc:
        return f"agent.mae_online in the graph: {exc}; or train it --in-process"
    return None


def _record_resume(out: Path, saved: dict, run_info: dict, at: dict | None = None) -> None:
    """run.json follows a resumed start's changed settings and keeps the earlier ones (train/run_json.py)."""
    from robohorizon_nodes.train.run_json import describe, record_resume  # noqa: PLC0415

    changed = record_resume(out, saved, run_info, at)
    if changed:
        _say(f"[resume] run.json: changed since the last start: {describe(changed)} (kept under 'resumes')")


def _train(args, cfg, out: Path, mae: Path, demos: Path, program, t_start: float, variant, saved: dict | None,
           run_info: dict) -> int:
    from robohorizon_nodes.train.run_builder import build_run  # noqa: PLC0415

    parts = build_run(args.task, args.agent, variant, cfg, out, mae, demos, program, _say)
    loop, kind = parts.loop, parts.kind
    try:
        if args.resume and loop.restore():
            s = loop.state
            _say(f"[resume] {out}: {s.env_steps} env steps, {s.updates} updates, {s.episodes} episodes")
        if saved is not None:   # after the replay and checkpoint opened: a refused resume records nothing
            at = {"env_steps": loop.state.env_steps, "updates": loop.state.updates, "episodes": loop.state.episodes}
            _record_resume(out, saved, run_info, at)
        plan = (f"{cfg.pretrain_updates} demo-only updates, then {cfg.steps} env steps with 1 update / "
                f"{cfg.train_ratio} env steps" if kind.online else
                f"{cfg.bc_updates} BC updates on the demo pool, no online steps")
        _say(f"[start] {args.agent} on {args.task}: {plan}; setup {time.monotonic() - t_start:.0f} s")
        with _StopFlag() as stop:
            outcome = loop.run(stop)
    finally:
        parts.close()
    if outcome == "stopped":
        print(f"robohorizon train: stopped at {loop.state.env_steps} env steps, {loop.state.updates} updates; "
              f"continue with --resume --out {out}", file=sys.stderr)
        return 130
    if not (out / "eval.json").is_file():
        _say(f"[done] no final evaluation (final_eval_episodes 0): robohorizon eval --run {out}")
        return 0
    result = json.loads((out / "eval.json").read_text())
    _say(json.dumps({k: v for k, v in result.items() if k != "per_episode"}))
    return 0
