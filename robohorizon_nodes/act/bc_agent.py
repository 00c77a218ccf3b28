"""The BC-alone baseline: an actor trained only by the BC loss on demos, on the same frozen features.

    learner = BCLearner(BCConfig(hidden=(512, 512)), feat_shape=(16, 128), seed=0)
    metrics = learner.update(batch)                 # batch: CONTRACT.md's replay batch (feat, action, is_first, ...)
    policy = BCPolicy(BCConfig(...), (16, 128), max_delta_m=0.02)
    policy.load_weights(learner.export_policy())
    action_sim = policy.act(feat (16, 128), explore=False)     # (4,) sim units, always accepted by the driver

The same Learner / Policy interface as the world-model agent (CONTRACT.md), no world model. The network is
FINDINGS.md's probe: flattened tokens (they beat mean-pooling) -> MLP 512-512 -> a normal over policy units with
mean tanh(.) and std (max - min) * sigmoid(.) + min (MV-MWM's actor std: 0.9 sigmoid + 0.1). The loss is the
BC term of §3.5, -ln p(a_e | feat_t), on every step whose next action is an expert's (Gaussian log-density of
the expert action clipped into [-1, 1]; the truncation's normaliser is left out, our choice: it only reweights
steps near the bounds). No previous action as input: FINDINGS.md saw such a policy learn to copy "stand still".
Time alignment (CONTRACT.md): feat[:, t] is the state before the action that batch["action"][:, t + 1] holds.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import os
from pathlib import Path

import numpy as np
import torch
from torch import nn

from robohorizon_nodes.act.action_space import ACTION_DIM, to_sim

BUNDLE_VERSION = 1


@dataclasses.dataclass
class BCConfig:
    hidden: tuple[int, ...] = (512, 512)   # FINDINGS.md's probe
    learning_rate: float = 3e-4            # the probe's Adam learning rate
    min_std: float = 0.1                   # MV-MWM actor: std = 0.9 * sigmoid + 0.1
    max_std: float = 1.0
    grad_clip: float = 100.0               # MV-MWM: clip 100
    explore_scale: float = 1.0             # exploration samples the normal (eval uses its mean)


class BCActor(nn.Module):
    """(B, N, D) features -> mean (B, 4) in (-1, 1) and std (B, 4)."""

    def __init__(self, cfg: BCConfig, feat_shape: tuple[int, int]):
        super().__init__()
        self.cfg = cfg
        layers, width = [], int(feat_shape[0] * feat_shape[1])
        for h in cfg.hidden:
            layers += [nn.Linear(width, h), nn.LayerNorm(h), nn.ELU()]
            width = h
        layers.append(nn.Linear(width, 2 * ACTION_DIM))
        self.net = nn.Sequential(*layers)

    def forward(self, feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.net(feat.flatten(start_dim=-2))
        mean_raw, std_raw = out.split(ACTION_DIM, dim=-1)
        std = (self.cfg.max_std - self.cfg.min_std) * torch.sigmoid(std_raw + 2.0) + self.cfg.min_std
        return torch.tanh(mean_raw), std


def _state_bytes(module: nn.Module) -> bytes:
    buf = io.BytesIO()
    torch.save(module.state_dict(), buf)
    return buf.getvalue()


class BCLearner:
    """CONTRACT.md's Learner for the BC actor: ``update``, ``export_policy``, ``save`` / ``load`` / ``restore``."""

    def __init__(self, cfg: BCConfig, feat_shape: tuple[int, int], seed: int = 0):
        self.cfg, self.feat_shape, self.seed = cfg, tuple(int(x) for x in feat_shape), int(seed)
        torch.manual_seed(self.seed)
        self.actor = BCActor(cfg, self.feat_shape)
        self.opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.learning_rate, eps=1e-5)
        self.updates = 0
        self.skipped_updates = 0

    def _check(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        for key in ("feat", "action", "is_first"):
            if key not in batch:
                raise ValueError(f"batch has no {key!r}")
        feat, action = np.asarray(batch["feat"]), np.asarray(batch["action"])
        if feat.ndim != 4 or tuple(feat.shape[2:]) != self.feat_shape:
            raise ValueError(f"batch['feat']: expected (B, T, {self.feat_shape[0]}, {self.feat_shape[1]}), "
                             f"got {feat.shape}")
        if action.shape != (*feat.shape[:2], ACTION_DIM):
            raise ValueError(f"batch['action']: expected {(*feat.shape[:2], ACTION_DIM)}, got {action.shape}")
        for key, arr in (("feat", feat), ("action", action)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"batch[{key!r}] holds NaN or inf; no update applied")
        if feat.shape[1] < 2:
            raise ValueError("batch sequences need >= 2 steps (the BC target of step t is action[t + 1])")
        # Expert transitions: t and t + 1 in the same episode (not is_first at t + 1), both demo steps.
        valid = ~np.asarray(batch["is_first"], bool)[:, 1:]
        if "is_demo" in batch:
            demo = np.asarray(batch["is_demo"], bool)
            valid &= demo[:, :-1] & demo[:, 1:]
        return (torch.from_numpy(np.ascontiguousarray(feat[:, :-1], np.float32)),
                torch.from_numpy(np.clip(action[:, 1:], -1.0, 1.0).astype(np.float32)),
                torch.from_numpy(valid))

    def loss(self, batch: dict) -> tuple[torch.Tensor, dict]:
        feat, target, valid = self._check(batch)
        mean, std = self.actor(feat)
        logp = torch.distributions.Normal(mean, std).log_prob(target).sum(-1)  # (B, T-1)
        count = valid.sum().clamp(min=1)
        loss = -(logp * valid).sum() / count
        mse = (((mean - target) ** 2).mean(-1) * valid).sum() / count
        return loss, {"bc_loss": float(loss.detach()), "bc_mse": float(mse.detach()), "bc_steps": float(valid.sum()),
                      "bc_std": float(std.mean().detach())}

    def update(self, batch: dict) -> dict[str, float]:
        self.actor.train()
        loss, metrics = self.loss(batch)
        if not torch.isfinite(loss):
            self.skipped_updates += 1
            return metrics | {"skipped_updates": float(self.skipped_updates)}
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        metrics["grad_norm"] = float(nn.utils.clip_grad_norm_(self.actor.parameters(), self.cfg.grad_clip))
        self.opt.step()
        self.updates += 1
        return metrics | {"updates": float(self.updates), "skipped_updates": float(self.skipped_updates)}

    def export_policy(self) -> dict:
        weights = _state_bytes(self.actor)
        return {"version": BUNDLE_VERSION, "kind": "bc", "config": dataclasses.asdict(self.cfg),
                "feat_shape": list(self.feat_shape), "updates": self.updates, "weights": weights,
                "sha256": hashlib.sha256(weights).hexdigest()}

    def state(self) -> dict:
        return {"config": dataclasses.asdict(self.cfg), "feat_shape": list(self.feat_shape), "seed": self.seed,
                "actor": self.actor.state_dict(), "opt": self.opt.state_dict(), "updates": self.updates,
                "skipped_updates": self.skipped_updates, "torch_rng": torch.get_rng_state()}

    def save(self, path: str | os.PathLike) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            torch.save(self.state(), f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)

    def restore(self, path: str | os.PathLike) -> None:
        state = torch.load(path, map_location="cpu", weights_only=False)
        if tuple(state["feat_shape"]) != self.feat_shape:
            raise ValueError(f"{path}: feat_shape {state['feat_shape']} differs from {self.feat_shape}")
        self.actor.load_state_dict(state["actor"])
        self.opt.load_state_dict(state["opt"])
        self.updates, self.skipped_updates = int(state["updates"]), int(state["skipped_updates"])
        torch.set_rng_state(state["torch_rng"])

    @classmethod
    def load(cls, path: str | os.PathLike) -> "BCLearner":
        state = torch.load(path, map_location="cpu", weights_only=False)
        cfg = state["config"]
        learner = cls(BCConfig(**(cfg | {"hidden": tuple(cfg["hidden"])})), tuple(state["feat_shape"]),
                      state["seed"])
        learner.restore(path)
        return learner


class BCPolicy:
    """CONTRACT.md's Policy for the BC actor: ``load_weights``, ``reset``, ``act(feat (N, D), explore)``."""

    def __init__(self, cfg: BCConfig, feat_shape: tuple[int, int], max_delta_m: float, seed: int = 0):
        self.cfg, self.feat_shape, self.max_delta_m = cfg, tuple(int(x) for x in feat_shape), float(max_delta_m)
        self.actor = BCActor(cfg, self.feat_shape).eval()
        self.generator = torch.Generator().manual_seed(int(seed))
        self.version = -1

    def load_weights(self, bundle: dict) -> None:
        if hashlib.sha256(bundle["weights"]).hexdigest() != bundle["sha256"]:
            raise ValueError("policy weights: sha256 mismatch (corrupt bundle)")
        if bundle.get("kind") != "bc" or tuple(bundle["feat_shape"]) != self.feat_shape:
            raise ValueError(f"policy weights: kind {bundle.get('kind')!r} feat_shape {bundle.get('feat_shape')} "
                             f"do not fit a BC policy on {self.feat_shape}")
        state = torch.load(io.BytesIO(bundle["weights"]), map_location="cpu", weights_only=True)
        self.actor.load_state_dict(state)
        self.version = int(bundle.get("updates", 0))

    def reset(self) -> None:
        """No recurrent state (the interface's episode start)."""

    def act(self, feat: np.ndarray, explore: bool) -> np.ndarray:
        feat = np.asarray(feat, np.float32)
        if feat.shape != self.feat_shape:
            raise ValueError(f"feat: expected {self.feat_shape}, got {feat.shape}")
        with torch.inference_mode():
            mean, std = self.actor(torch.from_numpy(feat)[None])
            a = mean
            if explore:
                noise = torch.randn(mean.shape, generator=self.generator)
                a = (mean + self.cfg.explore_scale * std * noise).clamp(-1.0, 1.0)
        return to_sim(a[0].numpy(), self.max_delta_m)
