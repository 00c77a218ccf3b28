"""Generate successful scripted-expert demonstrations into an episode store (plus DIR/demos.mcap).

Example:
    robohorizon demos --task phone_on_base --num 50 --out data/demos/phone_on_base --seed 0 --resolution 64

Seeds are tried in order from --seed; a seed whose demo fails is reported and the next seed is used, so the
store holds exactly --num successful episodes and the same arguments give the same episodes. The MCAP file
carries the same steps as /robohorizon/observation and /robohorizon/action messages (ros2msg schemas).

--action-noise SIGMA_M records DART demos (sim/action_noise.py): the expert executes its xyz plus Gaussian noise on
half its moving steps and the store holds its own action, so the demos show how it corrects from off-path states.
Clean demos stay the default: the gain depends on the policy's input and on the task (docs/train.md). On
put_rubbish_in_bin, BC alone from the front camera (the paper's and this project's policy input) measured 7% on
0.02 m noisy demos against 18% on clean ones, while BC reading the front and wrist cameras (benchmarks/view_bc.py)
measured 70% on 0.01 m noisy demos against 25% (two training seeds each); on stack_wine the same front-and-wrist
policy measured 61% on clean demos and less on every noise tried (0.005 m 36%, 0.01 m 28%, 0.02 m 0%; one seed each).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from robohorizon_nodes.cli.config_args import add_config_arguments, config_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, metavar="T", help="task name (see `robohorizon tasks`)")
    parser.add_argument("--num", type=int, required=True, metavar="N", help="number of successful demos to write")
    parser.add_argument("--out", required=True, metavar="DIR", help="episode store directory (must be new or empty)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="first initial-state seed (default 0)")
    parser.add_argument("--resolution", type=int, default=None, metavar="R",
                        help="square image size in pixels (default: the preset's; 64, 96 and 128 are tested)")
    add_config_arguments(parser, "sim", default_preset="cpu", preset_help="paper = 96 px")
    parser.add_argument("--max-failures", type=int, default=None, metavar="K",
                        help="give up after K failed seeds (default: max(10, N))")
    parser.add_argument("--action-noise", type=float, default=0.0, metavar="SIGMA_M",
                        help="per-axis Gaussian noise (metres) on the xyz the expert executes while its own action is "
                             "recorded, so the demos show corrections from off-path states (DART); only moving steps "
                             "are perturbed (default 0: clean demos; measured to help one task of two, and only a "
                             "policy that also reads the wrist camera: docs/train.md)")
    parser.add_argument("--action-noise-prob", type=float, default=0.5, metavar="P",
                        help="chance that a moving step is perturbed when --action-noise is set (default 0.5)")
    parser.add_argument("--no-mcap", action="store_true", help="skip writing DIR/demos.mcap")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from robohorizon_nodes.data.episode_store import EpisodeStore
    from robohorizon_nodes.sim.action_noise import ActionNoise
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.robot import JOINT_NAMES
    from robohorizon_nodes.sim.scene import Scene
    from robohorizon_nodes.sim.tasks import task_class

    task_class(args.task)  # an unknown name: exit 2 in cli.main
    if args.num < 1:
        print("robohorizon demos: --num must be at least 1", file=sys.stderr)
        return 2
    out = Path(args.out)
    if (out / "meta" / "episodes.jsonl").is_file() and (out / "meta" / "episodes.jsonl").stat().st_size > 0:
        print(f"robohorizon demos: {out} already holds episodes; choose a new --out", file=sys.stderr)
        return 2
    try:
        ActionNoise(args.action_noise, args.action_noise_prob)
    except ValueError as err:
        print(f"robohorizon demos: {err}", file=sys.stderr)
        return 2
    overrides = {} if args.resolution is None else {"resolution": args.resolution}
    cfg = config_from_args(args, "sim", overrides)  # ConfigError -> exit 2 in cli.main
    max_failures = args.max_failures if args.max_failures is not None else max(10, args.num)

    store = EpisodeStore(out)
    failed: list[int] = []
    seed = args.seed
    with Scene(cfg) as scene:
        camera_k = scene.camera_k
        bar = tqdm(total=args.num, desc=f"demos {args.task}", unit="demo", disable=args.no_progress)
        while len(store) < args.num:
            # Seeded by the episode seed, so a store's episodes do not depend on which seeds failed before them.
            noise = ActionNoise(args.action_noise, args.action_noise_prob, seed) if args.action_noise > 0 else None
            episode = rollout_expert(scene, args.task, seed, noise=noise)
            if episode.succeeded:
                store.append(episode)
                bar.update(1)
            else:
                failed.append(seed)
                bar.write(f"seed {seed}: expert demo failed after {len(episode)} steps; trying seed {seed + 1}")
                if len(failed) > max_failures:
                    bar.close()
                    print(f"robohorizon demos: {len(failed)} seeds failed ({failed}); giving up", file=sys.stderr)
                    return 1
            seed += 1
        bar.close()

    if not args.no_mcap:
        from robohorizon_nodes.data.mcap_io import write_episodes_mcap

        count = write_episodes_mcap(out / "demos.mcap", iter(store), camera_k, control_hz=cfg.control_hz,
                                    joint_names=list(JOINT_NAMES))
        print(f"wrote {out / 'demos.mcap'} ({count} messages)")
    seeds = [row["seed"] for row in store.index]
    print(f"wrote {len(store)} demos of {args.task} to {out} (seeds {seeds[0]}..{seeds[-1]}, "
          f"{sum(r['length'] for r in store.index)} steps, {cfg.resolution} px"
          + (f", action noise {args.action_noise} m on {args.action_noise_prob:.0%} of moving steps"
             if args.action_noise > 0 else "") + f"); failed seeds: {failed or 'none'}")
    return 0
