"""Which representation a run's world model sees (SenseConfig.representation), made and loaded by one pair of calls.

    run_dir = make_representation(cfg, demo_dirs, tasks, run_dir)   # trains (kmv_mae, tcn) or checks (pretrained)
    model = load_representation(run_dir)                           # .cfg, .tokens, .encode_front(uint8 frames)

Every kind leaves RUN_DIR/checkpoint.pt, so FrontEncoder, the replay and the nodes take any of them as ``mae_run``:
a KMV-MAE pretraining checkpoint (no ``kind`` key, sense/pretrain.py), ``kind: tcn`` (weights of
sense/tcn.TimeContrastiveEncoder), or ``kind: pretrained`` (the config naming the local TorchScript file; nothing
is copied).
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from robohorizon_nodes.config import from_dict
from robohorizon_nodes.data.atomic import atomic_torch_save
from robohorizon_nodes.sense.config import SenseConfig

CHECKPOINT = "checkpoint.pt"


def make_representation(cfg: SenseConfig, demo_dirs: list[str], tasks: list[str], run_dir: str | os.PathLike,
                        printer: Callable[[str], None] = print) -> Path:
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if cfg.representation == "kmv_mae":
        from robohorizon_nodes.sense.pretrain_data import build_pretrainer  # noqa: PLC0415

        trainer = build_pretrainer(cfg, demo_dirs, tasks, run_dir)
        if trainer.restore():
            printer(f"[mae] resuming pretraining at step {trainer.step}")
        trainer.train(cfg.steps, progress=False)
    elif cfg.representation == "tcn":
        train_tcn(cfg, demo_dirs, tasks, run_dir, printer)
    elif cfg.representation == "pretrained":
        from robohorizon_nodes.sense.pretrained_encoder import load_pretrained_encoder  # noqa: PLC0415

        model = load_pretrained_encoder(cfg)       # ValueError without a usable local checkpoint
        printer(f"[encoder] frozen {cfg.pretrained_name} encoder from {cfg.pretrained_checkpoint}: "
                f"{model.tokens} tokens x {model.width}")
        atomic_torch_save({"kind": "pretrained", "config": dataclasses.asdict(cfg)}, run_dir / CHECKPOINT)
    else:
        raise ValueError(f"representation {cfg.representation!r} unknown")
    return run_dir


def train_tcn(cfg: SenseConfig, demo_dirs: list[str], tasks: list[str], run_dir: Path,
              printer: Callable[[str], None] = print) -> list[float]:
    """``cfg.steps`` triplet-loss steps of ``cfg.batch_size`` triplets on the demos' views (resumable); the loss
    of every step is returned and kept in the checkpoint."""
    from robohorizon_nodes.sense.pretrain_data import load_demos  # noqa: PLC0415
    from robohorizon_nodes.sense.tcn import TimeContrastiveEncoder, sample_triplets, triplet_loss  # noqa: PLC0415

    episodes = [ep.images for eps in load_demos(demo_dirs, tasks).values() for ep in eps]
    torch.manual_seed(cfg.seed)
    model = TimeContrastiveEncoder(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
    rng = np.random.default_rng(cfg.seed)
    path, losses, step = run_dir / CHECKPOINT, [], 0
    if path.is_file():
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimiser"])
        losses, step = list(ckpt["losses"]), int(ckpt["step"])
        rng.bit_generator.state = ckpt["numpy_rng"]
        printer(f"[tcn] resuming at step {step}")
    t0 = time.monotonic()
    while step < cfg.steps:
        triplet = (torch.from_numpy(x) for x in sample_triplets(episodes, cfg.batch_size, cfg.tcn_negative_gap, rng))
        loss = triplet_loss(model, *triplet, margin=cfg.tcn_margin)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        step += 1
        losses.append(float(loss.detach()))
        if step % cfg.log_every == 0 or step == cfg.steps:
            printer(f"[tcn] step {step}/{cfg.steps} triplet loss {np.mean(losses[-cfg.log_every:]):.4f} "
                    f"({time.monotonic() - t0:.0f} s)")
        if step % cfg.checkpoint_every == 0 or step == cfg.steps:
            atomic_torch_save({"kind": "tcn", "config": dataclasses.asdict(cfg), "model": model.state_dict(),
                               "optimiser": opt.state_dict(), "step": step, "losses": losses,
                               "numpy_rng": rng.bit_generator.state}, path)
    return losses


def load_representation(run_dir: str | os.PathLike) -> torch.nn.Module:
    """The frozen model of a representation run directory, in eval mode."""
    path = Path(run_dir) / CHECKPOINT
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    kind = ckpt.get("kind", "kmv_mae")
    cfg = from_dict(SenseConfig, ckpt["config"], where=str(path))
    if kind == "kmv_mae":
        from robohorizon_nodes.sense.pretrain import load_pretrained  # noqa: PLC0415

        return load_pretrained(run_dir)
    if kind == "tcn":
        from robohorizon_nodes.sense.tcn import TimeContrastiveEncoder  # noqa: PLC0415

        model = TimeContrastiveEncoder(cfg)
    elif kind == "pretrained":
        from robohorizon_nodes.sense.pretrained_encoder import load_pretrained_encoder  # noqa: PLC0415

        return load_pretrained_encoder(cfg)
    else:
        raise ValueError(f"{path}: unknown representation kind {kind!r}")
    model.load_state_dict(ckpt["model"])
    return model.eval()
