"""Render one PNG of the four camera views at the key moments of one expert demo per task.

Example:
    robohorizon contact-sheet --all --out contact_sheet.png
    robohorizon contact-sheet --task stack_wine --seed 3 --resolution 96 --out wine.png

Key moments (``--moments``): ``gripper`` (default) the first frame, every gripper change and the last frame;
``stages`` the first frame, every frame where a stage completes, and the last frame. Each moment is a 2x2
tile (front | left_shoulder / right_shoulder | wrist); one row per task.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from robohorizon_nodes.cli.config_args import add_config_arguments, config_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--task", action="append", metavar="T", help="task to show (repeatable)")
    which.add_argument("--all", action="store_true", help="every registered task")
    parser.add_argument("--out", required=True, metavar="PNG", help="output image path (.png)")
    parser.add_argument("--seed", type=int, default=0, help="demo seed (the next seed is used if it fails)")
    parser.add_argument("--resolution", type=int, default=None, help="view size in pixels (default: preset's)")
    add_config_arguments(parser, "sim", default_preset="cpu")
    parser.add_argument("--scale", type=int, default=2, help="pixel upscaling of each view (default 2)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.add_argument("--moments", choices=("gripper", "stages"), default="gripper",
                        help="which frames: gripper changes (default) or stage completions, plus first and last")


def key_moments(gripper_open: np.ndarray) -> list[int]:
    """Frame indices: first, each frame where the commanded gripper state changed, last."""
    changes = [int(t) for t in np.flatnonzero(np.diff(gripper_open) != 0) + 1]
    return sorted({0, *changes, len(gripper_open) - 1})


def stage_moments(stage: np.ndarray) -> list[int]:
    """Frame indices: first, each frame where the completed-stage count rose, last."""
    rises = [int(t) for t in np.flatnonzero(np.diff(stage) > 0) + 1]
    return sorted({0, *rises, len(stage) - 1})


def _tile(views: np.ndarray, scale: int) -> np.ndarray:
    """(4, H, W, 3) -> (2H*scale, 2W*scale, 3): front, left_shoulder / right_shoulder, wrist."""
    top = np.concatenate([views[0], views[1]], axis=1)
    bottom = np.concatenate([views[2], views[3]], axis=1)
    tile = np.concatenate([top, bottom], axis=0)
    return np.repeat(np.repeat(tile, scale, axis=0), scale, axis=1)


def run(args: argparse.Namespace) -> int:
    import cv2
    from tqdm import tqdm

    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.scene import Scene
    from robohorizon_nodes.sim.tasks import TASKS, task_class

    names = list(TASKS) if args.all else args.task
    for name in names:
        task_class(name)  # an unknown name: exit 2 in cli.main, before any rendering
    if not args.out.lower().endswith(".png"):
        print("robohorizon contact-sheet: --out must end in .png", file=sys.stderr)
        return 2
    overrides = {} if args.resolution is None else {"resolution": args.resolution}
    cfg = config_from_args(args, "sim", overrides)  # ConfigError -> exit 2 in cli.main

    label_h, label_w = 22, 260
    rows = []
    with Scene(cfg) as scene:
        for name in tqdm(names, desc="contact sheet", unit="task", disable=args.no_progress):
            for seed in range(args.seed, args.seed + 10):
                episode = rollout_expert(scene, name, seed)
                if episode.succeeded:
                    break
            moments = (stage_moments(episode.stage) if args.moments == "stages"
                       else key_moments(episode.gripper_open))
            tiles = []
            for t in moments:
                tile = _tile(episode.images[t], args.scale)
                band = np.full((label_h, tile.shape[1], 3), 255, np.uint8)
                cv2.putText(band, f"t={t} stage {episode.stage[t]}", (3, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                            (0, 0, 0), 1, cv2.LINE_AA)
                tiles.append(np.concatenate([band, tile], axis=0))
                tiles.append(np.full((tiles[-1].shape[0], 4, 3), 255, np.uint8))
            strip = np.concatenate(tiles, axis=1)
            label = np.full((strip.shape[0], label_w, 3), 255, np.uint8)
            status = "success" if episode.succeeded else "FAILED"
            for i, text in enumerate([name, f"seed {episode.seed}, {len(episode)} steps", status]):
                cv2.putText(label, text, (4, 40 + 20 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
            rows.append(np.concatenate([label, strip], axis=1))
    width = max(r.shape[1] for r in rows)
    sheet = np.concatenate([np.pad(r, ((0, 6), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), sheet[..., ::-1]):
        print(f"robohorizon contact-sheet: could not write {out}", file=sys.stderr)
        return 1
    print(f"wrote {out} ({sheet.shape[1]}x{sheet.shape[0]} px, {len(rows)} task(s))")
    return 0
