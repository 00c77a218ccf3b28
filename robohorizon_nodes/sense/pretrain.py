"""KMV-MAE pretraining on stored expert demos (paper §3.3), and loading the frozen encoder for the world model.

    trainer = build_pretrainer(cfg, demo_dirs, tasks, run_dir)        # sense.pretrain_data: demos, labels, split
    trainer.train(steps, reporter=PretrainReport(trainer))            # sense.report: eval.json, PNG grids
    model = load_pretrained(run_dir)       # KMVMAE in eval mode; model.encode_front(images) -> (B, N, D)

This module is the trainer alone: the optimiser step, the learning-rate schedule, checkpoints, TensorBoard scalars.

Device: ``cfg.device`` (``robohorizon pretrain --device``; auto = CUDA when present). Masks are drawn on the CPU
(their generator is) and moved to the batch; checkpoints are read onto the CPU and load on either kind of machine.
``load_pretrained`` gives a CPU model: the frozen encoder caches features once and encodes an actor's single frames,
where a GPU round trip buys nothing.

Run directory:
    RUN_DIR/checkpoint.pt      model, optimiser, step, every RNG state, config (written atomically)
    RUN_DIR/config.json        the SenseConfig used
    RUN_DIR/tb/                TensorBoard scalars (train/*, eval/*)
    RUN_DIR/images/step_XXXXXX.png   held-out key-horizons (sense.report)
    RUN_DIR/eval.json          the latest held-out evaluation (sense.report)
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import random
import time
from pathlib import Path

import numpy as np
import torch

from robohorizon_nodes.config import from_dict
from robohorizon_nodes.data.atomic import atomic_torch_save
from robohorizon_nodes.sense.config import SenseConfig
from robohorizon_nodes.sense.key_horizon_batch import KeyHorizonSampler
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter
from robohorizon_nodes.sense.kmv_mae import KMVMAE, training_loss
from robohorizon_nodes.torch_device import resolve_device, to_device

CHECKPOINT = "checkpoint.pt"




# ---- training -------------------------------------------------------------------------------------------------
class KMVMAEPretrainer:
    def __init__(self, cfg: SenseConfig, run_dir: str | os.PathLike, train_episodes: list, train_rewards: list,
                 held_episodes: list, held_rewards: list, reward_source_used: str = "episode.reward"):
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        (self.run_dir / "images").mkdir(parents=True, exist_ok=True)
        segmenter = KeyHorizonSegmenter.from_config(cfg)
        self.train_data = KeyHorizonSampler(train_episodes, train_rewards, cfg.frames, cfg.segments, segmenter)
        self.held_data = KeyHorizonSampler(held_episodes, held_rewards, cfg.frames, cfg.segments, segmenter)
        self.reward_source_used = reward_source_used
        torch.manual_seed(cfg.seed)
        random.seed(cfg.seed)
        self.device = resolve_device(cfg.device)
        self.model = KMVMAE(cfg).to(self.device)   # built on the CPU first: the same initial weights on any device
        self.optimiser = torch.optim.AdamW(self.model.parameters(), lr=cfg.learning_rate,
                                           weight_decay=cfg.weight_decay, betas=(0.9, 0.95))
        self.rng = np.random.default_rng(cfg.seed)
        self.mask_generator = torch.Generator().manual_seed(cfg.seed)
        self.step = 0

    # -- checkpoints --
    def save(self) -> Path:
        path = self.run_dir / CHECKPOINT
        atomic_torch_save({
            "model": self.model.state_dict(), "optimiser": self.optimiser.state_dict(), "step": self.step,
            "config": dataclasses.asdict(self.cfg), "numpy_rng": self.rng.bit_generator.state,
            "mask_rng": self.mask_generator.get_state(), "torch_rng": torch.get_rng_state(),
            "python_rng": random.getstate(),
        }, path)
        return path

    def restore(self) -> bool:
        path = self.run_dir / CHECKPOINT
        if not path.is_file():
            return False
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        arch = ("resolution", "stem_channels", "width", "encoder_depth", "decoder_width", "decoder_depth", "heads",
                "frames", "masking")
        saved = ckpt["config"]
        diff = [k for k in arch if list(np.atleast_1d(saved[k])) != list(np.atleast_1d(getattr(self.cfg, k)))]
        if diff:
            raise ValueError(f"{path}: checkpoint was trained with different {diff}; use its preset or a new --out")
        self.model.load_state_dict(ckpt["model"])
        self.optimiser.load_state_dict(ckpt["optimiser"])
        self.step = int(ckpt["step"])
        self.rng.bit_generator.state = ckpt["numpy_rng"]
        self.mask_generator.set_state(ckpt["mask_rng"])
        torch.set_rng_state(ckpt["torch_rng"])
        random.setstate(ckpt["python_rng"])
        return True

    # -- one update --
    def learning_rate(self, step: int) -> float:
        """Linear warm-up then cosine decay to 10% over ``cfg.steps`` (MAE recipe)."""
        cfg = self.cfg
        if step < cfg.warmup_steps:
            return cfg.learning_rate * (step + 1) / cfg.warmup_steps
        progress = min(1.0, (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps))
        return cfg.learning_rate * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * progress)))

    def train_step(self) -> dict[str, float]:
        batch = self.train_data.sample(self.cfg.batch_size, self.rng)
        lr = self.learning_rate(self.step)
        for group in self.optimiser.param_groups:
            group["lr"] = lr
        self.model.train()
        images, rewards = to_device(batch.images, self.device), to_device(batch.rewards, self.device)
        out, control = training_loss(self.model, images, rewards, self.rng, self.mask_generator)
        self.optimiser.zero_grad(set_to_none=True)
        out["loss"].backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.grad_clip)
        self.optimiser.step()
        self.step += 1
        return {"loss": out["loss"].item(), "recon_loss": out["recon_loss"].item(),
                "reward_loss": out["reward_loss"].item(), "grad_norm": float(grad_norm), "lr": lr,
                "control_batch": float(control)}

    # -- the loop --
    def train(self, steps: int, progress: bool = True, reporter=None) -> dict:
        """Train until ``self.step == steps``. With a ``reporter`` (:class:`robohorizon_nodes.sense.report.PretrainReport`)
        it evaluates and draws every ``cfg.image_every`` steps and returns its final report, else ``{"step": ...}``."""
        from torch.utils.tensorboard import SummaryWriter  # noqa: PLC0415
        from tqdm import tqdm  # noqa: PLC0415

        cfg = self.cfg
        (self.run_dir / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=2))
        writer = SummaryWriter(str(self.run_dir / "tb"), purge_step=self.step)
        bar = tqdm(total=steps, initial=self.step, desc="pretrain KMV-MAE", unit="step", disable=not progress,
                   dynamic_ncols=True)
        t0, s0 = time.perf_counter(), self.step
        try:
            while self.step < steps:
                stats = self.train_step()
                bar.update(1)
                if self.step % cfg.log_every == 0 or self.step == steps:
                    rate = (self.step - s0) * cfg.batch_size / max(1e-9, time.perf_counter() - t0)
                    stats["samples_per_s"] = rate
                    for k, v in stats.items():
                        writer.add_scalar(f"train/{k}", v, self.step)
                    bar.set_postfix(loss=f"{stats['loss']:.3f}", rec=f"{stats['recon_loss']:.3f}",
                                    rew=f"{stats['reward_loss']:.4f}")
                if reporter is not None and self.step % cfg.image_every == 0 and self.step < steps:
                    result = reporter.periodic()  # the final one comes from reporter.report()
                    for k in ("recon_mse", "reward_pearson_r", "reward_mae"):
                        writer.add_scalar(f"eval/{k}", result[k], self.step)
                if self.step % cfg.checkpoint_every == 0 or self.step == steps:
                    self.save()
        finally:
            bar.close()
            writer.close()
        rate = (self.step - s0) * cfg.batch_size / max(1e-9, time.perf_counter() - t0)
        if reporter is None:
            return {"step": self.step, "train_samples_per_s": rate}
        return reporter.report(train_samples_per_s=rate)

def load_pretrained(run_dir: str | os.PathLike) -> KMVMAE:
    """The KMV-MAE of a pretraining run, in eval mode, for ``encode_front`` in the world model."""
    ckpt = torch.load(Path(run_dir) / CHECKPOINT, map_location="cpu", weights_only=False)
    model = KMVMAE(from_dict(SenseConfig, ckpt["config"], where=str(run_dir)))
    model.load_state_dict(ckpt["model"])
    return model.eval()
