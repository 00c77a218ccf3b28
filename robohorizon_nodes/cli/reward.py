"""Generate a task's multi-stage plan and staged dense reward program, gate it on expert demos, plot it.

Examples:
    robohorizon reward --task phone_on_base                        # offline plan compiler, 2 fresh demos
    robohorizon reward --task phone_on_base --demos data/demos/phone_on_base --check --out reward.png
    robohorizon reward --task stack_wine --backend openai --base-url http://127.0.0.1:8000/v1 --model local

Prints the Stage-1 plan, the Stage-2 program and the gate report (one line per attempt, then the JSON).
--check runs the accepted program over the demos and plots reward per step with the keyframes
(sense.keyframes, the ARM/PerAct heuristic) and the ground-truth stage changes (the episode's stage column)
marked. Network answers are cached (config/recognize.yaml: cache_dir); a cached run needs no network.
With --demos DIR, the accepted program's rewards and stages for every episode of the task are written into
that store (meta["reward_labels"] records the program; the simulator's stages are kept there as sim_stage):
`robohorizon pretrain` trains its reward head on these labels, so run this step before it.
Exit status: 0 accepted, 1 no program passed the gate, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from robohorizon_nodes.cli.config_args import add_config_arguments, config_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, metavar="T", help="task name (see `robohorizon tasks`)")
    parser.add_argument("--backend", choices=("offline", "openai"), default=None,
                        help="offline = the plan compiler (default in config/recognize.yaml); openai = any "
                             "OpenAI-compatible chat endpoint")
    parser.add_argument("--base-url", default=None, metavar="URL",
                        help="OpenAI-compatible endpoint, e.g. http://127.0.0.1:8000/v1 (openai backend)")
    parser.add_argument("--model", default=None, metavar="M", help="chat model name (openai backend)")
    parser.add_argument("--api-key-env", default=None, metavar="VAR",
                        help="environment variable holding the API key (default OPENAI_API_KEY; any non-empty "
                             "value for a local server, none needed on 127.0.0.1)")
    parser.add_argument("--max-attempts", type=int, default=None, metavar="K",
                        help="programs to ask for before giving up, the gate's reason fed back each time")
    add_config_arguments(parser, "recognize", default_preset=None, preset_help="cpu, paper, local_llm")
    parser.add_argument("--demos", default=None, metavar="DIR",
                        help="episode store with expert demos of the task (default: record --num-demos fresh ones); "
                             "once a program passes the gate, the rewards and stages it gives every episode of the "
                             "task are written into this store (what `robohorizon pretrain` trains on)"),
    parser.add_argument("--num-demos", type=int, default=None, metavar="N",
                        help="demos to gate on: the first N of --demos, or N freshly recorded (default: all / 2)")
    parser.add_argument("--check", action="store_true",
                        help="run the program over the demos and plot reward per step to --out")
    parser.add_argument("--out", default="reward_check.png", metavar="PNG", help="plot file for --check")
    parser.add_argument("--save-dir", default=None, metavar="DIR",
                        help="write plan.txt, reward_program.py, gate_report.json, conversation.json to DIR/<task>/")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _fail(message: str) -> int:
    print(f"robohorizon reward: {message}", file=sys.stderr)
    return 2


def _load_demos(args, cfg, spec) -> list:
    if args.demos:
        from tqdm import tqdm

        from robohorizon_nodes.data.episode_store import EpisodeStore, EpisodeStoreError

        try:
            store = EpisodeStore(args.demos, create=False)
        except EpisodeStoreError as exc:
            raise ValueError(str(exc)) from None
        rows = store.indices_of(spec.name)[: args.num_demos]
        if not rows:
            raise ValueError(f"{args.demos} holds no episodes of {spec.name}")
        return [store.load(i, with_images=False)
                for i in tqdm(rows, desc="load demos", unit="demo", disable=args.no_progress)]
    from robohorizon_nodes.recognize.label import record_gate_demos

    count = args.num_demos or cfg.gate_demos
    return record_gate_demos(spec.name, count, cfg.demo_resolution_px, progress=not args.no_progress)


def _keyframes(episode) -> tuple[list[int], str]:
    try:
        from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter
    except ImportError:
        return [], "no sense.keyframes"
    try:
        from robohorizon_nodes.config import load_section

        segmenter = KeyHorizonSegmenter.from_config(load_section("sense"))
    except Exception:  # noqa: BLE001 -- a missing/changed sense config still leaves the default heuristic
        segmenter = KeyHorizonSegmenter()
    return segmenter.keyframes(episode.joint_vel, episode.gripper_open), "keyframes (sense.keyframes)"


def plot_check(episodes, labels, num_stages: int, title: str, out: Path) -> None:
    """Reward per step (left axis) and program stages (right axis), one panel per demo, events marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    shown = list(zip(episodes, labels))[:6]
    fig, axes = plt.subplots(len(shown), 1, figsize=(9, 2.6 * len(shown)), squeeze=False, sharex=False)
    for ax, (ep, (rewards, stages)) in zip(axes[:, 0], shown):
        steps = np.arange(len(rewards))
        ax.plot(steps, rewards, color="tab:blue", lw=1.5, label="reward")
        keyframes, kf_label = _keyframes(ep)
        for i, k in enumerate(keyframes):
            ax.axvline(k, color="tab:orange", ls="--", lw=1, label=kf_label if i == 0 else None)
        truth = np.asarray(ep.reward_labels["sim_stage"]) if ep.reward_labels else ep.stage  # the simulator's
        changes = np.flatnonzero(np.diff(truth) > 0) + 1
        for i, t in enumerate(changes):
            ax.axvline(t, color="tab:green", ls="-", lw=2, alpha=0.5,
                       label="true stage change (episode.stage)" if i == 0 else None)
        twin = ax.twinx()
        twin.step(steps, stages, where="post", color="tab:red", lw=1, alpha=0.7, label="program stages")
        twin.set_ylim(-0.2, num_stages + 0.4)
        twin.set_ylabel("completed stages")
        ax.set_ylabel("reward")
        ax.set_title(f"{ep.task} seed {ep.seed} ({'success' if ep.succeeded else 'failure'})", fontsize=9)
        handles = ax.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
        ax.legend(handles=handles, fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("control step")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def write_store_labels(store_dir: str, task: str, result, cfg) -> int:
    """Label every ``task`` episode of the store with the accepted program and write the labels into it (what
    ``robohorizon pretrain`` trains its reward head on); returns the number of episodes labelled."""
    from robohorizon_nodes.data.episode_store import EpisodeStore
    from robohorizon_nodes.recognize.label import label_episodes

    store = EpisodeStore(store_dir, create=False)
    rows = store.indices_of(task)
    labels = label_episodes([store.load(i, with_images=False) for i in rows], result.program, cfg)
    provenance = {"program_sha256": result.program.sha256, "backend": result.report.backend,
                  "model": result.report.model, "written_by": "robohorizon reward"}
    for i, (rewards, stages) in zip(rows, labels):
        store.write_reward_labels(i, rewards, stages, provenance)
    return len(rows)


def run(args: argparse.Namespace) -> int:
    from robohorizon_nodes.config import ConfigError
    from robohorizon_nodes.recognize.label import RewardProgramError, label_episodes
    from robohorizon_nodes.recognize.service import RewardService, save_generation
    from robohorizon_nodes.sim.tasks import make_task

    spec = make_task(args.task).spec  # an unknown name: exit 2 in cli.main
    overrides = {}
    try:
        for key, value in (("backend", args.backend), ("base_url", args.base_url), ("model", args.model),
                           ("api_key_env", args.api_key_env), ("max_attempts", args.max_attempts)):
            if value is not None:
                overrides[key] = value
        cfg = config_from_args(args, "recognize", overrides)
    except ConfigError as exc:
        return _fail(str(exc))
    if args.num_demos is not None and args.num_demos < 1:
        return _fail("--num-demos must be at least 1")
    try:
        demos = _load_demos(args, cfg, spec)
    except ValueError as exc:
        return _fail(str(exc))
    except RewardProgramError as exc:     # the expert itself failed too often to give demos
        print(f"robohorizon reward: {exc}", file=sys.stderr)
        return 1

    result = RewardService(cfg).generate(spec, demos)
    report = result.report
    print(f"== plan ({report.backend}, {report.model})\n{result.plan}\n")
    print(f"== program{' (accepted)' if result.ok else ' (last rejected)'}\n{result.last_source}")
    print("== gate report")
    for a in report.attempts:
        print(f"attempt {a.attempt}: {'ACCEPTED' if a.accepted else 'rejected'} [{a.check}] {a.reason} "
              f"(llm {a.llm_seconds:.2f} s{', cached' if a.cached else ''}, gate {a.gate_seconds:.2f} s)")
    if report.error:
        print(f"error: {report.error}")
    print(json.dumps(report.to_json() | {"attempts": [{k: v for k, v in a.items() if k != "program"}
                                                      for a in report.to_json()["attempts"]]}, indent=1))
    if args.save_dir:
        print(f"saved to {save_generation(result, args.save_dir)}")
    if not result.ok:
        print(f"robohorizon reward: no program for {spec.name} passed the gate", file=sys.stderr)
        return 1
    if args.demos:
        try:
            count = write_store_labels(args.demos, spec.name, result, cfg)
        except RewardProgramError as exc:
            print(f"robohorizon reward: {exc}", file=sys.stderr)
            return 1
        print(f"labels: rewards and stages of {count} {spec.name} episode(s) written into {args.demos}")
    if args.check:
        try:
            labels = label_episodes(demos, result.program, cfg)
        except RewardProgramError as exc:
            print(f"robohorizon reward: {exc}", file=sys.stderr)
            return 1
        out = Path(args.out)
        plot_check(demos, labels, len(spec.stages),
                   f"{spec.name}: {report.backend} ({report.model}), program {result.program.sha256[:12]}", out)
        returns = [float(r.sum()) for r, _ in labels]
        print(f"check: {len(labels)} demo(s), return per demo {', '.join(f'{x:.1f}' for x in returns)}; "
              f"plot written to {out}")
    return 0
