"""The learner: one update = a world-model step on a replay batch, then an actor and a critic step on
imagination started from the batch's (detached) posterior states. Exports the policy's weights; checkpoints
atomically and resumes bit-identically (every RNG and optimiser state is in the checkpoint).

Randomness: module initialisation uses torch's global RNG seeded with ``seed``; every sample of an update
(latents, imagined actions) comes from the learner's own ``torch.Generator`` (seed + 1). There is no numpy
randomness here (the replay owns its sampler).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
from pathlib import Path

import numpy as np
import torch

from robohorizon_nodes.act.action_space import ACTION_DIM
from robohorizon_nodes.act.behavior import Behavior, bc_loss
from robohorizon_nodes.act.config import AgentConfig
from robohorizon_nodes.config import from_dict
from robohorizon_nodes.data.atomic import atomic_torch_save
from robohorizon_nodes.plan.world_model import WorldModel

FLOAT_KEYS = ("feat", "action", "reward")
BOOL_KEYS = ("is_first", "is_demo")
INT_KEYS = ("steps_to_horizon_end",)


def check_batch(batch: dict[str, np.ndarray], feat_shape: tuple[int, int]) -> None:
    """Raise ValueError naming the key for a missing key, a wrong shape or a non-finite value."""
    for key in FLOAT_KEYS + BOOL_KEYS + INT_KEYS:
        if key not in batch:
            raise ValueError(f"batch has no {key!r} (keys: {sorted(batch)})")
    b, t = np.shape(batch["reward"])[:2] if np.ndim(batch["reward"]) == 2 else (None, None)
    if b is None:
        raise ValueError(f"batch['reward'] must be (B, T), got shape {np.shape(batch['reward'])}")
    shapes = {"feat": (b, t, *feat_shape), "action": (b, t, ACTION_DIM), "reward": (b, t), "is_first": (b, t),
              "is_demo": (b, t), "steps_to_horizon_end": (b, t)}
    for key, shape in shapes.items():
        if tuple(np.shape(batch[key])) != tuple(shape):
            raise ValueError(f"batch[{key!r}] must have shape {shape}, got {np.shape(batch[key])}")
    for key in FLOAT_KEYS:
        if not np.isfinite(batch[key]).all():
            raise ValueError(f"batch[{key!r}] holds NaN or inf ({int((~np.isfinite(batch[key])).sum())} values)")
    if (np.asarray(batch["steps_to_horizon_end"]) < 1).any():
        raise ValueError("batch['steps_to_horizon_end'] must be >= 1 everywhere")


@contextlib.contextmanager
def frozen(module: torch.nn.Module):
    """No parameter gradients for ``module`` inside (gradients still flow through its activations)."""
    flags = [p.requires_grad for p in module.parameters()]
    module.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in zip(module.parameters(), flags):
            p.requires_grad_(flag)


def _adam(params, lr: float, cfg: AgentConfig) -> torch.optim.Optimizer:
    # AdamW: decoupled weight decay (MV-MWM's 1e-6 is applied outside the Adam moments too).
    return torch.optim.AdamW(params, lr=lr, eps=cfg.adam_eps, weight_decay=cfg.weight_decay)


class Learner:
    def __init__(self, cfg: AgentConfig, feat_shape: tuple[int, int], seed: int):
        self.cfg = cfg
        self.feat_shape = (int(feat_shape[0]), int(feat_shape[1]))
        self.seed = int(seed)
        torch.manual_seed(self.seed)
        self.world_model = WorldModel(cfg, self.feat_shape, ACTION_DIM)
        self.behavior = Behavior(cfg, self.world_model.rssm.feature_dim, ACTION_DIM)
        self.wm_opt = _adam(self.world_model.parameters(), cfg.wm_lr, cfg)
        self.actor_opt = _adam(self.behavior.actor.parameters(), cfg.actor_lr, cfg)
        self.critic_opt = _adam(self.behavior.critic.parameters(), cfg.critic_lr, cfg)
        self.generator = torch.Generator().manual_seed(self.seed + 1)
        self.updates = 0
        self.skipped_updates = 0

    # ---- one update ---------------------------------------------------------------------------------------------
    def _autocast(self):
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.cfg.precision == "bf16")

    def _step(self, opt: torch.optim.Optimizer, loss: torch.Tensor, params) -> bool:
        """Backward, clip, step; False (and no step) when the loss or the gradient norm is not finite."""
        opt.zero_grad(set_to_none=True)
        if not torch.isfinite(loss):
            return False
        loss.backward()
        norm = torch.nn.utils.clip_grad_norm_(params, self.cfg.grad_clip)
        if not torch.isfinite(norm):
            opt.zero_grad(set_to_none=True)
            return False
        opt.step()
        return True

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        """One world-model + actor + critic update from a replay batch (CONTRACT.md keys) -> metrics."""
        check_batch(batch, self.feat_shape)
        feat = torch.as_tensor(np.asarray(batch["feat"], dtype=np.float32))
        action = torch.as_tensor(np.asarray(batch["action"], dtype=np.float32))
        reward = torch.as_tensor(np.asarray(batch["reward"], dtype=np.float32))
        is_first = torch.as_tensor(np.asarray(batch["is_first"], dtype=bool))
        is_demo = torch.as_tensor(np.asarray(batch["is_demo"], dtype=bool))
        steps_left = torch.as_tensor(np.asarray(batch["steps_to_horizon_end"], dtype=np.int64))
        cfg = self.cfg
        skipped = False

        with self._autocast():
            wm_loss, metrics, post = self.world_model.loss(feat, action, reward, is_first, self.generator)
        if not self._step(self.wm_opt, wm_loss, self.world_model.parameters()):
            skipped = True
        else:
            stride = cfg.imag_start_stride  # (T/stride * B, ...) posterior states as imagination starts
            start = {k: v.detach()[::stride].flatten(0, 1) for k, v in post.items()}
            starts_left = steps_left.transpose(0, 1)[::stride].flatten()
            magnitude = self.behavior.reward_magnitude.clone()
            with frozen(self.world_model), self._autocast():
                actor_loss, critic_loss, ac_metrics = self.behavior.losses(self.world_model, start, starts_left,
                                                                           self.generator)
                features = self.world_model.rssm.features({k: v.detach() for k, v in post.items()})
                demo_loss, demo_count = bc_loss(self.behavior.actor, features, action, is_demo, is_first)
            total_actor = actor_loss + cfg.bc_scale * demo_loss
            if not (torch.isfinite(total_actor) and torch.isfinite(critic_loss)):
                self.behavior.reward_magnitude.copy_(magnitude)
                skipped = True
            else:
                ok = self._step(self.actor_opt, total_actor, self.behavior.actor.parameters())
                ok = ok and self._step(self.critic_opt, critic_loss, self.behavior.critic.parameters())
                skipped = not ok
            metrics.update(ac_metrics, actor_loss=actor_loss, critic_loss=critic_loss, bc_loss=demo_loss,
                           bc_transitions=demo_count)
        if skipped:
            self.skipped_updates += 1
        else:
            self.updates += 1
            if self.updates % cfg.slow_target_every == 0:
                self.behavior.update_target()
        out = {k: float(v.detach()) if torch.is_tensor(v) else float(v) for k, v in metrics.items()}
        out.update(updates=float(self.updates), skipped_updates=float(self.skipped_updates))
        return out

    # ---- policy export --------------------------------------------------------------------------------------------
    def policy_state_dict(self) -> dict[str, torch.Tensor]:
        """What the Policy needs: the world model's encoder and RSSM, and the actor."""
        parts = {"encoder": self.world_model.encoder, "rssm": self.world_model.rssm, "actor": self.behavior.actor}
        return {f"{name}.{k}": v.detach().clone() for name, mod in parts.items() for k, v in mod.state_dict().items()}

    def export_policy(self, version: int | None = None) -> dict:
        """-> {version, config (dict), feat_shape, weights (bytes of a torch.save'd state dict), sha256}."""
        buf = io.BytesIO()
        torch.save(self.policy_state_dict(), buf)
        weights = buf.getvalue()
        return {"version": int(self.updates if version is None else version), "config": dataclasses.asdict(self.cfg),
                "feat_shape": list(self.feat_shape), "weights": weights, "sha256": hashlib.sha256(weights).hexdigest()}

    # ---- checkpoints --------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"config": dataclasses.asdict(self.cfg), "feat_shape": list(self.feat_shape), "seed": self.seed,
                "world_model": self.world_model.state_dict(), "behavior": self.behavior.state_dict(),
                "wm_opt": self.wm_opt.state_dict(), "actor_opt": self.actor_opt.state_dict(),
                "critic_opt": self.critic_opt.state_dict(), "generator": self.generator.get_state(),
                "torch_rng": torch.get_rng_state(), "updates": self.updates, "skipped_updates": self.skipped_updates}

    def save(self, path: str | Path) -> None:
        """Atomic: temp file + fsync + os.replace."""
        atomic_torch_save(self.state_dict(), Path(path))

    def restore(self, path: str | Path) -> None:
        state = torch.load(Path(path), map_location="cpu", weights_only=False)
        if tuple(state["feat_shape"]) != self.feat_shape:
            raise ValueError(f"checkpoint {path} has feat_shape {state['feat_shape']}, learner {self.feat_shape}")
        self.world_model.load_state_dict(state["world_model"])
        self.behavior.load_state_dict(state["behavior"])
        self.wm_opt.load_state_dict(state["wm_opt"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        self.updates, self.skipped_updates = int(state["updates"]), int(state["skipped_updates"])

    @classmethod
    def load(cls, path: str | Path) -> "Learner":
        state = torch.load(Path(path), map_location="cpu", weights_only=False)
        learner = cls(from_dict(AgentConfig, state["config"], where=str(path)), tuple(state["feat_shape"]),
                      state["seed"])
        learner.restore(path)
        return learner
