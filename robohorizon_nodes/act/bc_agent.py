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
steps near the bounds). Time alignment (CONTRACT.md): feat[:, t] is the state before the action that
batch["action"][:, t + 1] holds, so batch["action"][:, t] is the action before it (zeros at an episode start).

Inputs and training are what a probe on these features measured to work (FINDINGS.md, "Behaviour cloning on
frozen features", phone_on_base, 50 held-out seeds): the previous action beside the tokens (``prev_action``:
without it the gripper chatters, 25.6 toggles per failed episode against 3.8, and success fell from 36% to 2%;
only its xyz by default, ``prev_action_gripper``: with the previous gripper the policy never lets go),
tokens standardised per dimension (``standardize``: running moments over every training batch, exported with the
weights so the policy normalises as training did), AdamW at 1e-3 with a one-cycle schedule over the run's
``schedule_updates`` (with every choice of the earlier BC at once, Adam 3e-4 constant and neither input change,
the probe fell to 0%). The previous action the policy feeds at run time is its own last action as the replay
stores it (sim units and back: the gripper at exactly +-1), so training and acting see the same values.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import os

import numpy as np
import torch
from torch import nn

from robohorizon_nodes.act.lr_schedule import one_cycle
from robohorizon_nodes.config import register_section
from robohorizon_nodes.data.action_space import ACTION_DIM, as_replayed, to_sim
from robohorizon_nodes.data.atomic import atomic_torch_save, read_torch_checkpoint
from robohorizon_nodes.plan.running_norm import RunningNorm
from robohorizon_nodes.torch_device import resolve_device, to_device

BUNDLE_VERSION = 1


@register_section("bc")
@dataclasses.dataclass
class BCConfig:
    """The BC-alone baseline's network and training (config/bc.yaml holds presets)."""

    hidden: tuple[int, ...] = (512, 512)   # FINDINGS.md's probe
    prev_action: bool = True               # the previous action as an input (probe: 36% with it, 2% without)
    prev_action_gripper: bool = False      # measured (docs/train.md, phone_on_base, 700 updates, 2 seeds): with
                                           # the previous gripper the policy copies "closed" and never releases
                                           # (8%, 4% success); with the previous xyz only 18%, 34%;
                                           # at 2,500 updates 2% / 2% against 44% / 48%
    # How many of its own previous actions the actor reads, most recent first (zeros before the episode's start).
    # Why more than one: the expert stands still for 5 or 11 steps while the gripper closes or opens (32% of its
    # steps, three pauses an episode), and with only the last action a still arm can see no cue in the tokens
    # for when to move on; with k, the last k actions count the pause. Training steps whose window reaches before
    # their sequence's first step (and no episode start inside it) are left out of the loss: their history is
    # unknown, not zero. Measured (docs/train.md "where failed episodes end", phone_on_base, 2,500 updates, 50
    # held-out seeds, two seeds): k = 12 gives 42% / 40% against 44% / 48% at k = 1 (22 seeds lost, 17 gained),
    # a lower training NLL and more episodes that never grasp. Default 1.
    prev_actions: int = 1
    prev_action_dropout: float = 0.0       # share of training steps whose previous action is zeroed, so the
                                           # features must carry the moment to release (docs/train.md: with the
                                           # input the policy copies a closed gripper and never lets go)
    standardize: bool = True               # tokens standardised per dimension by running moments (the probe's)
    learning_rate: float = 1e-3            # the probe's AdamW peak learning rate
    weight_decay: float = 1e-2             # AdamW's default, as the probe
    schedule_updates: int = 0              # one-cycle schedule over this many updates; 0 = constant learning_rate
    warmup_fraction: float = 0.3           # one-cycle: share of schedule_updates rising to learning_rate
    min_std: float = 0.1                   # MV-MWM actor: std = 0.9 * sigmoid + 0.1
    max_std: float = 1.0
    grad_clip: float = 100.0               # MV-MWM: clip 100
    explore_scale: float = 1.0             # exploration samples the normal (eval uses its mean)

    def __post_init__(self):
        self.hidden = tuple(int(h) for h in self.hidden)

    def validate(self) -> None:
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ValueError(f"hidden must be positive layer widths, got {self.hidden}")
        if self.learning_rate <= 0 or self.weight_decay < 0:
            raise ValueError(f"learning_rate must be > 0 and weight_decay >= 0, got {self.learning_rate}, "
                             f"{self.weight_decay}")
        if self.prev_actions < 1:
            raise ValueError(f"prev_actions must be >= 1, got {self.prev_actions}")
        if not 0.0 <= self.prev_action_dropout < 1.0:
            raise ValueError(f"prev_action_dropout must be in [0, 1), got {self.prev_action_dropout}")
        if self.schedule_updates < 0 or not 0.0 < self.warmup_fraction < 1.0:
            raise ValueError(f"schedule_updates must be >= 0 and warmup_fraction in (0, 1), got "
                             f"{self.schedule_updates}, {self.warmup_fraction}")
        if not 0 < self.min_std < self.max_std:
            raise ValueError(f"need 0 < min_std < max_std, got {self.min_std}, {self.max_std}")

    @classmethod
    def from_dict(cls, d: dict) -> "BCConfig":
        """A stored config; fields it predates take the values that reproduce its network (no new inputs)."""
        legacy = {"prev_action": False, "standardize": False, "prev_action_gripper": True}
        fields = {f.name for f in dataclasses.fields(cls)}
        return cls(**(legacy | {k: v for k, v in d.items() if k in fields}))


def one_cycle_lr(cfg: BCConfig, update: int) -> float:
    """The learning rate of update ``update`` (0-based): constant without a schedule, else act/lr_schedule.py's
    one-cycle over schedule_updates peaking at learning_rate."""
    if cfg.schedule_updates <= 0:
        return cfg.learning_rate
    return one_cycle(cfg.learning_rate, cfg.schedule_updates, cfg.warmup_fraction, update)


class BCActor(nn.Module):
    """(B, N, D) features [, previous actions (B, k, 4), or (B, 4) when k = 1] -> mean (B, 4) in (-1, 1) and std
    (B, 4); k = cfg.prev_actions, most recent first."""

    def __init__(self, cfg: BCConfig, feat_shape: tuple[int, int]):
        super().__init__()
        self.cfg = cfg
        feat_dim = int(feat_shape[0] * feat_shape[1])
        self.norm = RunningNorm(feat_dim) if cfg.standardize else None
        layers, width = [], feat_dim + (ACTION_DIM * cfg.prev_actions if cfg.prev_action else 0)
        for h in cfg.hidden:
            layers += [nn.Linear(width, h), nn.LayerNorm(h), nn.ELU()]
            width = h
        layers.append(nn.Linear(width, 2 * ACTION_DIM))
        self.net = nn.Sequential(*layers)

    def forward(self, feat: torch.Tensor, prev_action: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        x = feat.flatten(start_dim=-2)
        if self.norm is not None:
            x = self.norm(x)
        if self.cfg.prev_action:
            if prev_action is None:
                raise ValueError("this BC actor takes the previous action as an input")
            if prev_action.dim() == x.dim():     # (..., 4): one previous action
                prev_action = prev_action.unsqueeze(-2)
            if prev_action.shape[-2:] != (self.cfg.prev_actions, ACTION_DIM):
                raise ValueError(f"previous actions: expected (..., {self.cfg.prev_actions}, {ACTION_DIM}), got "
                                 f"{tuple(prev_action.shape)}")
            if not self.cfg.prev_action_gripper:
                prev_action = torch.cat([prev_action[..., :3], torch.zeros_like(prev_action[..., 3:])], dim=-1)
            x = torch.cat([x, prev_action.flatten(start_dim=-2)], dim=-1)
        out = self.net(x)
        mean_raw, std_raw = out.split(ACTION_DIM, dim=-1)
        std = (self.cfg.max_std - self.cfg.min_std) * torch.sigmoid(std_raw + 2.0) + self.cfg.min_std
        return torch.tanh(mean_raw), std


def _state_bytes(module: nn.Module) -> bytes:
    buf = io.BytesIO()
    torch.save({k: v.detach().cpu() for k, v in module.state_dict().items()}, buf)   # policies act on the CPU
    return buf.getvalue()


def previous_actions(action: np.ndarray, is_first: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The actor's previous-action input for steps 0..T-2 of (B, T) sequences: (B, T-1, k, 4), entry j = the action
    before step t - j (``action[:, t - j]``), zero where that step is an episode's first or lies in an earlier
    episode; and (B, T-1) ``known``: False where the window reaches before the sequence's first step with no episode
    start inside it (that history exists but is not in the batch)."""
    b, t_len = is_first.shape
    episode = np.cumsum(is_first, axis=1)                        # (B, T): which episode of the sequence
    steps = np.arange(t_len - 1)
    out = np.zeros((b, t_len - 1, k, action.shape[-1]), np.float32)
    for j in range(k):
        src = steps - j
        ok = src >= 0
        srcc = np.clip(src, 0, None)
        same = ok[None] & (episode[:, srcc] == episode[:, steps]) & ~is_first[:, srcc]
        out[:, :, j] = np.where(same[..., None], action[:, srcc], 0.0)
    started = is_first[:, 0:1] | (episode[:, steps] > episode[:, 0:1])   # an episode starts at or after step 0
    known = (steps[None] >= k - 1) | started
    return out, known


class BCLearner:
    """CONTRACT.md's Learner for the BC actor: ``update``, ``export_policy``, ``save`` / ``load`` / ``restore``."""

    def __init__(self, cfg: BCConfig, feat_shape: tuple[int, int], seed: int = 0, device: str = "cpu"):
        self.cfg, self.feat_shape, self.seed = cfg, tuple(int(x) for x in feat_shape), int(seed)
        self.device = resolve_device(device)
        torch.manual_seed(self.seed)
        self.actor = BCActor(cfg, self.feat_shape).to(self.device)
        self.opt = torch.optim.AdamW(self.actor.parameters(), lr=one_cycle_lr(cfg, 0), eps=1e-5,
                                     weight_decay=cfg.weight_decay)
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
        prev, known = previous_actions(np.clip(action, -1.0, 1.0).astype(np.float32),
                                       np.asarray(batch["is_first"], bool), self.cfg.prev_actions)
        valid &= known
        return (to_device(feat[:, :-1], self.device, np.float32),
                to_device(np.clip(action[:, 1:], -1.0, 1.0).astype(np.float32), self.device),
                to_device(valid, self.device), to_device(prev, self.device))

    def loss(self, batch: dict, training: bool = False) -> tuple[torch.Tensor, dict]:
        feat, target, valid, prev = self._check(batch)
        if training and self.actor.norm is not None:
            self.actor.norm.update(feat.flatten(start_dim=-2)[valid])
        if training and self.cfg.prev_action_dropout > 0:
            keep = torch.rand(prev.shape[:-1]).to(self.device) >= self.cfg.prev_action_dropout
            prev = prev * keep.unsqueeze(-1)
        mean, std = self.actor(feat, prev)
        logp = torch.distributions.Normal(mean, std).log_prob(target).sum(-1)  # (B, T-1)
        count = valid.sum().clamp(min=1)
        loss = -(logp * valid).sum() / count
        mse = (((mean - target) ** 2).mean(-1) * valid).sum() / count
        return loss, {"bc_loss": float(loss.detach()), "bc_mse": float(mse.detach()), "bc_steps": float(valid.sum()),
                      "bc_std": float(std.mean().detach())}

    def update(self, batch: dict) -> dict[str, float]:
        self.actor.train()
        loss, metrics = self.loss(batch, training=True)
        if not torch.isfinite(loss):
            self.skipped_updates += 1
            return metrics | {"skipped_updates": float(self.skipped_updates)}
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        metrics["grad_norm"] = float(nn.utils.clip_grad_norm_(self.actor.parameters(), self.cfg.grad_clip))
        lr = one_cycle_lr(self.cfg, self.updates)
        for group in self.opt.param_groups:
            group["lr"] = lr
        metrics["bc_lr"] = lr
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
        """Atomic: temp file + fsync + rename (data/atomic.py)."""
        atomic_torch_save(self.state(), path)

    def restore(self, source: str | os.PathLike | dict, where: str = "(state given)") -> None:
        """From a checkpoint file, or its state already read (``where`` names its file in errors)."""
        state, path = (source, where) if isinstance(source, dict) else \
            (read_torch_checkpoint(source), source)
        if tuple(state["feat_shape"]) != self.feat_shape:
            raise ValueError(f"{path}: feat_shape {state['feat_shape']} differs from {self.feat_shape}")
        self.actor.load_state_dict(state["actor"])
        self.opt.load_state_dict(state["opt"])
        self.updates, self.skipped_updates = int(state["updates"]), int(state["skipped_updates"])
        torch.set_rng_state(state["torch_rng"])

    @classmethod
    def load(cls, path: str | os.PathLike, device: str = "cpu") -> "BCLearner":
        state = read_torch_checkpoint(path)
        learner = cls(BCConfig.from_dict(state["config"]), tuple(state["feat_shape"]), state["seed"], device=device)
        learner.restore(state, str(path))
        return learner


class BCPolicy:
    """CONTRACT.md's Policy for the BC actor: ``load_weights``, ``reset``, ``act(feat (N, D), explore)``."""

    def __init__(self, cfg: BCConfig, feat_shape: tuple[int, int], max_delta_m: float, seed: int = 0):
        self.cfg, self.feat_shape, self.max_delta_m = cfg, tuple(int(x) for x in feat_shape), float(max_delta_m)
        self.actor = BCActor(cfg, self.feat_shape).eval()
        self.generator = torch.Generator().manual_seed(int(seed))
        self.version = -1
        self.reset()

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
        """The interface's episode start: no previous action yet (the replay's zeros at is_first)."""
        self.prev_action = torch.zeros(1, self.cfg.prev_actions, ACTION_DIM)

    def act(self, feat: np.ndarray, explore: bool) -> np.ndarray:
        feat = np.asarray(feat, np.float32)
        if feat.shape != self.feat_shape:
            raise ValueError(f"feat: expected {self.feat_shape}, got {feat.shape}")
        with torch.inference_mode():
            mean, std = self.actor(torch.from_numpy(feat)[None], self.prev_action)
            a = mean
            if explore:
                noise = torch.randn(mean.shape, generator=self.generator)
                a = (mean + self.cfg.explore_scale * std * noise).clamp(-1.0, 1.0)
        # The actor's next input is the action as the replay serves it (the demos' actions it was trained on).
        last = torch.from_numpy(as_replayed(a[0].numpy(), self.max_delta_m))[None, None]
        self.prev_action = torch.cat([last, self.prev_action[:, :-1]], dim=1)
        return to_sim(a[0].numpy(), self.max_delta_m)
