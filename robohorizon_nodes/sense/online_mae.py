"""The KMV-MAE kept training during RL, as MV-MWM keeps training its MAE (one MAE update with every agent update).

    online = OnlineMAE(model, agent_cfg, seed)                 # model: the pretrained KMVMAE (trained in place)
    metrics = online.update(frames, reward, horizon_id, is_first)   # one masked-reconstruction step
    feat = online.encode_front(front)                          # (B, T, H, W, 3) uint8 -> (B, T, N, D), no grad

Clips come from the replay batch the agent update uses (``frames`` (B, T, V, H, W, 3) uint8, the stored views):
``mae_batch_size`` of them, each the key-horizon around a uniformly drawn step of a uniformly drawn sequence --
the steps of that sequence with the same ``horizon_id`` and no ``is_first`` inside, plus the keyframe that ends
it when the sequence holds it -- resampled to the MAE's ``frames`` as pretraining does (``resample_horizon``);
``segments: fixed_clip`` takes ``frames`` consecutive steps instead (MV-MWM: 4 consecutive frames). A key-horizon
cut by the sequence window is resampled from the part the batch holds. The loss is pretraining's
(``kmv_mae.training_loss``: view&tube masking, control batches at ``control_batch_fraction``).

Optimiser: MV-MWM's MAE optimiser, not our pretrainer's: AdamW at ``mae_lr`` with a linear warm-up over
``mae_warmup_updates``, eps ``adam_eps``, weight decay ``weight_decay``, gradient clip ``grad_clip`` (MVMWM_DEFAULTS.md:
Adam 3e-4, eps 1e-5, clip 100, wd 1e-6, 2,500-step warm-up). The world model gets the encoder's output without
gradient (``encode_front`` under no_grad): MV-MWM stops the world model's gradient into its features.
A non-finite loss or gradient norm skips the step (counted in ``skipped``), as the learner's other optimisers.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from robohorizon_nodes.sense.key_horizon_batch import resample_horizon
from robohorizon_nodes.sense.keyframes import KeyHorizon
from robohorizon_nodes.sense.kmv_mae import KMVMAE, training_loss
from robohorizon_nodes.torch_device import to_device


def batch_clips(frames: np.ndarray, reward: np.ndarray, horizon_id: np.ndarray, is_first: np.ndarray, clips: int,
                length: int, fixed_clip: bool, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``clips`` key-horizons (or fixed clips) of ``length`` frames from a replay batch.

    frames (B, T, V, H, W, 3) uint8, reward / horizon_id / is_first (B, T) -> images (clips, length, V, H, W, 3)
    uint8, rewards (clips, length) float32.
    """
    b, t = reward.shape
    picks = []
    for _ in range(clips):
        row, step = int(rng.integers(b)), int(rng.integers(t))
        start, end = step, step
        if fixed_clip:      # consecutive frames of one episode from ``step`` (back off at the window / episode end)
            while end + 1 < t and end - start + 1 < length and not is_first[row, end + 1]:
                end += 1
            while start > 0 and end - start + 1 < length and not is_first[row, start]:
                start -= 1
            idx = np.minimum(np.arange(start, start + length), end)
        else:
            same = horizon_id[row]
            while start > 0 and not is_first[row, start] and same[start - 1] == same[step]:
                start -= 1
            while end + 1 < t and not is_first[row, end + 1] and same[end + 1] == same[step]:
                end += 1
            if end + 1 < t and not is_first[row, end + 1]:
                end += 1    # the keyframe that closes the horizon opens the next one's labels (replay.horizon_labels)
            idx = resample_horizon(KeyHorizon(start, end), length, rng)
        picks.append((row, idx))
    images = np.stack([frames[row, idx] for row, idx in picks])
    rewards = np.stack([reward[row, idx] for row, idx in picks]).astype(np.float32)
    return images, rewards


class OnlineMAE:
    """Owns the KMV-MAE being trained online, its optimiser and its randomness (all in ``state_dict``)."""

    def __init__(self, model: KMVMAE, cfg, seed: int, device: torch.device | str = "cpu"):
        """model: moved to ``device`` (in place); clips are cut on the CPU and their masks drawn there, then moved."""
        self.device = torch.device(device)
        self.model, self.cfg = model.to(self.device), cfg
        self.optimiser = torch.optim.AdamW(model.parameters(), lr=cfg.mae_lr, eps=cfg.adam_eps,
                                           weight_decay=cfg.weight_decay)
        self.rng = np.random.default_rng(int(seed))
        self.mask_generator = torch.Generator().manual_seed(int(seed))
        self.updates = 0
        self.skipped = 0

    @property
    def feat_shape(self) -> tuple[int, int]:
        return int(self.model.tokens), int(self.model.cfg.width)

    def learning_rate(self) -> float:
        return self.cfg.mae_lr * min(1.0, (self.updates + 1) / self.cfg.mae_warmup_updates)

    @torch.no_grad()
    def encode_front(self, front: np.ndarray) -> torch.Tensor:
        """(B, T, H, W, 3) uint8 -> (B, T, N, D) float32 features of the current encoder on its device, no gradient."""
        self.model.eval()
        b, t = front.shape[:2]
        images = to_device(front, self.device).flatten(0, 1)
        return self.model.encode_front(images).float().view(b, t, *self.feat_shape)

    def update(self, frames: np.ndarray, reward: np.ndarray, horizon_id: np.ndarray,
               is_first: np.ndarray) -> dict[str, float]:
        """One MAE step on clips of the batch -> {mae_loss, mae_recon_loss, mae_reward_loss, mae_lr, ...}."""
        images, rewards = batch_clips(frames, reward, horizon_id, is_first, self.cfg.mae_batch_size,
                                      self.model.cfg.frames, self.model.cfg.segments == "fixed_clip", self.rng)
        lr = self.learning_rate()
        for group in self.optimiser.param_groups:
            group["lr"] = lr
        self.model.train()
        out, control = training_loss(self.model, to_device(images, self.device), to_device(rewards, self.device),
                                     self.rng, self.mask_generator)
        self.optimiser.zero_grad(set_to_none=True)
        loss = out["loss"]
        ok = bool(torch.isfinite(loss))
        if ok:
            loss.backward()
            norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.grad_clip)
            ok = bool(torch.isfinite(norm))
        if ok:
            self.optimiser.step()
            self.updates += 1
        else:
            self.optimiser.zero_grad(set_to_none=True)
            self.skipped += 1
        return {"mae_loss": float(loss.detach()), "mae_recon_loss": float(out["recon_loss"]),
                "mae_reward_loss": float(out["reward_loss"]), "mae_lr": lr, "mae_control_batch": float(control),
                "mae_updates": float(self.updates), "mae_skipped_updates": float(self.skipped)}

    # ---- checkpoints --------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"sense_config": dataclasses.asdict(self.model.cfg), "model": self.model.state_dict(),
                "optimiser": self.optimiser.state_dict(), "numpy_rng": self.rng.bit_generator.state,
                "mask_rng": self.mask_generator.get_state(), "updates": self.updates, "skipped": self.skipped}

    def load_state_dict(self, state: dict) -> None:
        self.model.load_state_dict(state["model"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.rng.bit_generator.state = state["numpy_rng"]
        self.mask_generator.set_state(state["mask_rng"])
        self.updates, self.skipped = int(state["updates"]), int(state["skipped"])
