"""Pretrain the KMV-MAE multi-view representation on stored expert demos (paper §3.3).

Rewards come from the demo store's reward labels: run `robohorizon reward --task T --demos DIR` first (it writes
them; launch_scripts/run.sh does), or pass --set reward_source=episode to use the stored reward column as it is.

Example:
    robohorizon pretrain --task phone_on_base --task put_item_in_drawer --demos data/demos \\
        --preset cpu --out runs/kmv_mae --steps 2000
    robohorizon pretrain ... --out runs/kmv_mae --steps 4000 --resume      # continue the same run
    robohorizon pretrain ... --preset paper --device cuda --out runs/kmv_mae_paper   # on a GPU
    (a larger --steps on resume recomputes the warm-up + cosine learning-rate schedule for the new total)

Writes RUN_DIR/checkpoint.pt (resumable), RUN_DIR/tb (TensorBoard), RUN_DIR/images/*.png (held-out
key-horizons, all four views: masked input / reconstruction / reconstruction from the front view alone / target)
and RUN_DIR/eval.json: held-out reconstruction MSE (overall and per view) and the Pearson correlation between
predicted and true rewards, both with the training masks and in the control setting ("front_only": each frame
alone, the front view fully visible -- what the world model gets from encode_front).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from robohorizon_nodes.cli.config_args import add_config_arguments, config_from_args
from robohorizon_nodes.config import ConfigError
from robohorizon_nodes.device_spec import DEVICE_HELP


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", action="append", required=True, metavar="T",
                        help="task name to train on (repeat for several tasks)")
    parser.add_argument("--demos", action="append", required=True, metavar="DIR",
                        help="episode store directory with expert demos (repeatable)")
    add_config_arguments(parser, "sense", default_preset="cpu",
                         preset_help="cpu, paper, or an ablation (mvmae, mwm, fixed_clip)")
    parser.add_argument("--out", required=True, metavar="RUN_DIR", help="run directory (created if missing)")
    parser.add_argument("--steps", type=int, default=None, help="total training steps (default: the preset's)")
    parser.add_argument("--resume", action="store_true",
                        help="continue from RUN_DIR/checkpoint.pt (model, optimiser, step, RNG states)")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch CPU threads (default: config `threads`, 0 = every core; "
                             "1 is faster when other jobs share the CPU)")
    parser.add_argument("--device", default=None, metavar="D",
                        help=f"where pretraining runs: {DEVICE_HELP}; the same as --set device=D (default auto). "
                             "The trained encoder loads on the CPU either way")
    parser.add_argument("--eval-only", action="store_true",
                        help="do not train: load RUN_DIR/checkpoint.pt, write the PNG grid and eval.json, print them "
                             "(pass the same --task/--demos/--preset/--set as for training: same held-out split)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    try:
        overrides = {}
        if args.steps is not None:
            overrides["steps"] = args.steps
        if args.threads is not None:
            overrides["threads"] = args.threads
        if args.device is not None:
            overrides["device"] = args.device
        cfg = config_from_args(args, "sense", overrides)
    except ConfigError as exc:
        print(f"robohorizon pretrain: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if args.eval_only and not (out / "checkpoint.pt").exists():
        print(f"robohorizon pretrain: --eval-only needs {out / 'checkpoint.pt'}", file=sys.stderr)
        return 2
    if (out / "checkpoint.pt").exists() and not (args.resume or args.eval_only):
        print(f"robohorizon pretrain: {out} already holds a checkpoint; pass --resume or choose another --out",
              file=sys.stderr)
        return 2
    for d in args.demos:
        if not (Path(d) / "meta" / "info.json").is_file():
            print(f"robohorizon pretrain: {d} is not an episode store (no meta/info.json)", file=sys.stderr)
            return 2

    import torch  # noqa: PLC0415

    from robohorizon_nodes.sense.pretrain_data import build_pretrainer  # noqa: PLC0415
    from robohorizon_nodes.sense.report import PretrainReport  # noqa: PLC0415

    from robohorizon_nodes.torch_device import resolve_device  # noqa: PLC0415

    try:                     # before the demos are read: a CUDA that is not there fails in a second
        device = resolve_device(cfg.device)
    except ValueError as exc:
        print(f"robohorizon pretrain: {exc}", file=sys.stderr)
        return 2
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    try:
        trainer = build_pretrainer(cfg, args.demos, args.task, out)
        if args.eval_only:
            trainer.restore()
            print(json.dumps(PretrainReport(trainer).report()))
            return 0
        if args.resume and trainer.restore():
            print(f"resumed {out} at step {trainer.step}", file=sys.stderr)
        elif args.resume:
            print(f"no checkpoint in {out}; starting fresh", file=sys.stderr)
    except ValueError as exc:
        print(f"robohorizon pretrain: {exc}", file=sys.stderr)
        return 2
    print(f"training on {len(trainer.train_data.episodes)} demos ({len(trainer.train_data.horizons)} key-horizons), "
          f"holding out {len(trainer.held_data.episodes)}; rewards from {trainer.reward_source_used}; on {device}",
          file=sys.stderr)
    result = trainer.train(cfg.steps, progress=not args.no_progress, reporter=PretrainReport(trainer))
    print(json.dumps(result))
    return 0
