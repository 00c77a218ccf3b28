"""The learner: one update = a world-model step on a replay batch, then an actor and a critic step on
imagination started from the batch's (detached) posterior states. Exports the policy's weights; checkpoints
atomically and resumes bit-identically (every RNG and optimiser state is in the checkpoint).

Randomness: module initialisation uses torch's global RNG seeded with ``seed``; every sample of an update
(latents, imagined actions) comes from the learner's own ``torch.Generator`` (seed + 1). The online MAE
(``agent.mae_online``) has its own numpy and torch generators (seed + 2), checkpointed with it; otherwise there is
no numpy randomness here (the replay owns its sampler).

``agent.mae_online`` (MV-MWM): the batch carries uint8 ``front`` and ``frames`` instead of ``feat``; each update
first takes one MAE step on the batch's multi-view key-horizons (MV-MWM's train.py trains the MAE before the agent
at every train step), then encodes ``front`` with the updated encoder, without gradient into it (MV-MWM stops the
world model's gradient into its features), for the world model. The exported policy carries that encoder.
``agent.proprio``: the batch carries ``proprio`` (B, T, PROPRIO_DIM), concatenated to the observation embedding.
``agent.compile``: ``torch.compile`` of the world-model loss and of the behaviour's losses; a compile error raises.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
from pathlib import Path

import numpy as np
import torch

from robohorizon_nodes.act.actor_input import actor_input, actor_input_dim, observed
from robohorizon_nodes.act.behavior import Behavior, bc_loss
from robohorizon_nodes.act.config import AgentConfig
from robohorizon_nodes.act.lr_schedule import one_cycle
from robohorizon_nodes.config import from_dict
from robohorizon_nodes.data.action_space import ACTION_DIM
from robohorizon_nodes.data.atomic import atomic_torch_save, read_torch_checkpoint
from robohorizon_nodes.data.episode import PROPRIO_DIM
from robohorizon_nodes.plan.world_model import WorldModel
from robohorizon_nodes.torch_device import resolve_device, to_device

FLOAT_KEYS = ("feat", "action", "reward")
BOOL_KEYS = ("is_first", "is_demo")
INT_KEYS = ("steps_to_horizon_end",)
FRAME_KEYS = ("front", "frames", "horizon_id")  # agent.mae_online: uint8 images (and key-horizons) instead of feat


def check_batch(batch: dict[str, np.ndarray], feat_shape: tuple[int, int], frames: bool = False,
                proprio: bool = False) -> None:
    """Raise ValueError naming the key for a missing key, a wrong shape or a non-finite value.

    frames: the batch carries ``front`` (B, T, H, W, 3) and ``frames`` (B, T, V, H, W, 3) uint8 and ``horizon_id``
    instead of ``feat`` (agent.mae_online). proprio: it carries ``proprio`` (B, T, PROPRIO_DIM) (agent.proprio).
    """
    float_keys = tuple(k for k in FLOAT_KEYS if k != "feat" or not frames) + (("proprio",) if proprio else ())
    for key in float_keys + BOOL_KEYS + INT_KEYS + (FRAME_KEYS if frames else ()):
        if key not in batch:
            raise ValueError(f"batch has no {key!r} (keys: {sorted(batch)})")
    b, t = np.shape(batch["reward"])[:2] if np.ndim(batch["reward"]) == 2 else (None, None)
    if b is None:
        raise ValueError(f"batch['reward'] must be (B, T), got shape {np.shape(batch['reward'])}")
    shapes = {"action": (b, t, ACTION_DIM), "reward": (b, t), "is_first": (b, t),
              "is_demo": (b, t), "steps_to_horizon_end": (b, t)}
    if frames:
        shapes["horizon_id"] = (b, t)
        for key, ndim in (("front", 5), ("frames", 6)):
            arr = batch[key]
            if np.asarray(arr).dtype != np.uint8 or np.ndim(arr) != ndim or tuple(np.shape(arr)[:2]) != (b, t) \
                    or np.shape(arr)[-1] != 3:
                raise ValueError(f"batch[{key!r}] must be uint8 ({b}, {t}, {'V, ' if ndim == 6 else ''}H, W, 3), "
                                 f"got {np.asarray(arr).dtype} {np.shape(arr)}")
    else:
        shapes["feat"] = (b, t, *feat_shape)
    if proprio:
        shapes["proprio"] = (b, t, PROPRIO_DIM)
    for key, shape in shapes.items():
        if tuple(np.shape(batch[key])) != tuple(shape):
            raise ValueError(f"batch[{key!r}] must have shape {shape}, got {np.shape(batch[key])}")
    for key in float_keys:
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
    """mae: with agent.mae_online, the pretrained KMVMAE to keep training (the learner owns it from then on)."""

    def __init__(self, cfg: AgentConfig, feat_shape: tuple[int, int], seed: int, mae=None, device: str = "cpu"):
        self.cfg = cfg
        self.device = resolve_device(device)
        self.feat_shape = (int(feat_shape[0]), int(feat_shape[1]))
        self.seed = int(seed)
        self.online_mae = None
        if cfg.mae_online:
            from robohorizon_nodes.sense.online_mae import OnlineMAE  # noqa: PLC0415 (only the online path needs it)

            if mae is None:
                raise ValueError("agent.mae_online: the learner trains the KMV-MAE online and needs it (mae=...)")
            self.online_mae = OnlineMAE(mae, cfg, self.seed + 2, self.device)
            if self.online_mae.feat_shape != self.feat_shape:
                raise ValueError(f"mae: encodes {self.online_mae.feat_shape} features, learner feat_shape "
                                 f"{self.feat_shape}")
        elif mae is not None:
            raise ValueError("mae: given, but agent.mae_online is false (the features are cached and the MAE frozen)")
        torch.manual_seed(self.seed)
        self.world_model = WorldModel(cfg, self.feat_shape, ACTION_DIM).to(self.device)
        feature_dim = self.world_model.rssm.feature_dim
        self.behavior = Behavior(cfg, feature_dim, ACTION_DIM,
                                 actor_input_dim(feature_dim, self.feat_shape, cfg)).to(self.device)
        self.wm_opt = _adam(self.world_model.parameters(), cfg.wm_lr, cfg)
        self.actor_opt = _adam(self.behavior.actor.parameters(), cfg.actor_lr, cfg)
        self.critic_opt = _adam(self.behavior.critic.parameters(), cfg.critic_lr, cfg)
        self.generator = torch.Generator(device=self.device).manual_seed(self.seed + 1)
        self.updates = 0
        self.skipped_updates = 0
        self._compiled = None   # agent.compile: (world-model loss, behaviour losses); errors propagate, no fallback
        if cfg.compile:         # FINDINGS.md: 1.07-1.7x on this CPU at deter 200-512
            self._compiled = (torch.compile(self.world_model.loss), torch.compile(self.behavior.losses))

    # ---- one update ---------------------------------------------------------------------------------------------
    def _autocast(self):
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.cfg.precision == "bf16")

    def _step(self, opt: torch.optim.Optimizer, loss: torch.Tensor, params) -> bool:
        """Backward, clip, step; False (and no step) when the loss or the gradient norm is not finite."""
        opt.zero_grad(set_to_none=True)
        if not torch.isfinite(loss):
            return False
        loss.backward()
        return self._clip_and_step(opt, params)

    def _clip_and_step(self, opt: torch.optim.Optimizer, params) -> bool:
        norm = torch.nn.utils.clip_grad_norm_(params, self.cfg.grad_clip)
        if not torch.isfinite(norm):
            opt.zero_grad(set_to_none=True)
            return False
        opt.step()
        return True

    def _actor_critic_step(self, actor_loss: torch.Tensor, critic_loss: torch.Tensor) -> bool:
        """The actor's step, then the critic's (none after a failed actor step). Compiled, both losses come out of
        one graph whose backward runs once (inductor donates its buffers), so one backward of their sum: the
        gradients are the same, as the critic reads detached features and returns and the actor's return reads
        only the slow target critic."""
        actor_params, critic_params = self.behavior.actor.parameters(), self.behavior.critic.parameters()
        if self._compiled is None:
            return (self._step(self.actor_opt, actor_loss, actor_params)
                    and self._step(self.critic_opt, critic_loss, critic_params))
        self.actor_opt.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        (actor_loss + critic_loss).backward()
        return self._clip_and_step(self.actor_opt, actor_params) and self._clip_and_step(self.critic_opt,
                                                                                         critic_params)

    def _start_rows(self, is_demo: torch.Tensor) -> torch.Tensor | slice:
        """The batch rows imagination starts from: all, or with agent.imag_starts "demo" the demo rows (all rows
        when the batch holds none, so the critic and the actor's imagination term still get starts)."""
        if self.cfg.imag_starts == "all":
            return slice(None)
        demo_rows = is_demo[:, 0]
        return demo_rows if bool(demo_rows.any()) else slice(None)

    def actor_lr(self) -> float:
        """The actor's learning rate for the next update: agent.actor_cycle_updates' one-cycle, then actor_lr."""
        cfg = self.cfg
        if self.updates < cfg.actor_cycle_updates:
            return one_cycle(cfg.actor_cycle_lr, cfg.actor_cycle_updates, update=self.updates)
        return cfg.actor_lr

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        """One world-model + actor + critic update from a replay batch (CONTRACT.md keys) -> metrics
        (with agent.mae_online first one MAE step, its metrics prefixed ``mae_``)."""
        cfg = self.cfg
        check_batch(batch, self.feat_shape, frames=cfg.mae_online, proprio=cfg.proprio)
        mae_metrics = {}
        if self.online_mae is not None:
            mae_metrics = self.online_mae.update(batch["frames"], batch["reward"], batch["horizon_id"],
                                                 batch["is_first"])
            feat = self.online_mae.encode_front(batch["front"])
        else:
            feat = to_device(batch["feat"], self.device, np.float32)
        dev = self.device
        proprio = to_device(batch["proprio"], dev, np.float32) if cfg.proprio else None
        action = to_device(batch["action"], dev, np.float32)
        reward = to_device(batch["reward"], dev, np.float32)
        is_first = to_device(batch["is_first"], dev, bool)
        is_demo = to_device(batch["is_demo"], dev, bool)
        steps_left = to_device(batch["steps_to_horizon_end"], dev, np.int64)
        skipped = False

        with self._autocast():
            wm_loss_fn = self._compiled[0] if self._compiled else self.world_model.loss
            wm_loss, metrics, post = wm_loss_fn(feat, action, reward, is_first, self.generator, proprio)
        if not self._step(self.wm_opt, wm_loss, self.world_model.parameters()):
            skipped = True
        else:
            stride = cfg.imag_start_stride  # (T/stride * B', ...) posterior states as imagination starts
            rows = self._start_rows(is_demo)
            start = {k: v.detach()[::stride][:, rows].flatten(0, 1) for k, v in post.items()}
            starts_left = steps_left.transpose(0, 1)[::stride][:, rows].flatten()
            norm_state = self.behavior.norm_state()
            with frozen(self.world_model), self._autocast():
                obs = None   # (T, B, O): the observation input of each posterior step, with agent.actor_obs
                if cfg.actor_reads_obs:
                    with torch.no_grad():
                        obs = observed(self.world_model.encoder, feat, action).transpose(0, 1)
                start_obs = None if obs is None else obs[::stride][:, rows].flatten(0, 1)
                behavior_losses = self._compiled[1] if self._compiled else self.behavior.losses
                actor_loss, critic_loss, ac_metrics = behavior_losses(self.world_model, start, starts_left,
                                                                      self.generator, start_obs)
                features = self.world_model.rssm.features({k: v.detach() for k, v in post.items()})
                demo_loss, demo_count = bc_loss(self.behavior.actor, actor_input(features, obs, cfg.actor_state),
                                                action, is_demo, is_first, normalised=cfg.bc_truncated_nll)
            total_actor = actor_loss + cfg.bc_scale * demo_loss
            actor_lr = self.actor_lr()
            for group in self.actor_opt.param_groups:
                group["lr"] = actor_lr
            if not (torch.isfinite(total_actor) and torch.isfinite(critic_loss)):
                self.behavior.restore_norm_state(norm_state)
                skipped = True
            else:
                ok = self._actor_critic_step(total_actor, critic_loss)
                skipped = not ok
            metrics.update(ac_metrics, actor_loss=actor_loss, critic_loss=critic_loss, bc_loss=demo_loss,
                           bc_transitions=demo_count, actor_lr=actor_lr, imag_starts=starts_left.numel())
        if skipped:
            self.skipped_updates += 1
        else:
            self.updates += 1
            if self.updates % cfg.slow_target_every == 0:
                self.behavior.update_target()
        out = {k: float(v.detach()) if torch.is_tensor(v) else float(v) for k, v in metrics.items()}
        out.update(updates=float(self.updates), skipped_updates=float(self.skipped_updates), **mae_metrics)
        return out

    # ---- policy export --------------------------------------------------------------------------------------------
    def policy_state_dict(self) -> dict[str, torch.Tensor]:
        """What the Policy needs: the world model's encoder and RSSM, and the actor; with agent.mae_online also the
        KMV-MAE's front encoder (``mae.*``: the weights ``encode_front`` reads, not the MAE's decoder)."""
        parts = {"encoder": self.world_model.encoder, "rssm": self.world_model.rssm, "actor": self.behavior.actor}
        state = {f"{name}.{k}": v.detach().cpu().clone() for name, mod in parts.items()
                 for k, v in mod.state_dict().items()}   # on the CPU: actors act there (torch_device.py)
        if self.online_mae is not None:
            from robohorizon_nodes.sense.kmv_mae import front_encoder_state  # noqa: PLC0415

            state |= {f"mae.{k}": v for k, v in front_encoder_state(self.online_mae.model).items()}
        return state

    def export_policy(self, version: int | None = None) -> dict:
        """-> {version, config (dict), feat_shape, weights (bytes of a torch.save'd state dict), sha256}; with
        agent.mae_online also mae_config (the KMV-MAE's SenseConfig as a dict: the Policy builds its encoder)."""
        buf = io.BytesIO()
        torch.save(self.policy_state_dict(), buf)
        weights = buf.getvalue()
        bundle = {"version": int(self.updates if version is None else version), "config": dataclasses.asdict(self.cfg),
                  "feat_shape": list(self.feat_shape), "weights": weights,
                  "sha256": hashlib.sha256(weights).hexdigest()}
        if self.online_mae is not None:
            bundle["mae_config"] = dataclasses.asdict(self.online_mae.model.cfg)
        return bundle

    # ---- checkpoints --------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"config": dataclasses.asdict(self.cfg), "feat_shape": list(self.feat_shape), "seed": self.seed,
                "world_model": self.world_model.state_dict(), "behavior": self.behavior.state_dict(),
                "wm_opt": self.wm_opt.state_dict(), "actor_opt": self.actor_opt.state_dict(),
                "critic_opt": self.critic_opt.state_dict(), "generator": self.generator.get_state(),
                "torch_rng": torch.get_rng_state(), "updates": self.updates, "skipped_updates": self.skipped_updates,
                **({"online_mae": self.online_mae.state_dict()} if self.online_mae is not None else {})}

    def save(self, path: str | Path) -> None:
        """Atomic: temp file + fsync + os.replace."""
        atomic_torch_save(self.state_dict(), Path(path))

    def restore(self, source: str | Path | dict, where: str = "(state given)") -> None:
        """From a checkpoint file or a state already read with :func:`read_checkpoint` (one read of ~50 MB);
        ``where`` names a state's file in errors."""
        state, path = (source, where) if isinstance(source, dict) else (read_checkpoint(source), source)
        if tuple(state["feat_shape"]) != self.feat_shape:
            raise ValueError(f"checkpoint {path} has feat_shape {state['feat_shape']}, learner {self.feat_shape}")
        self.world_model.load_state_dict(state["world_model"])
        self.behavior.load_state_dict(state["behavior"])
        self.wm_opt.load_state_dict(state["wm_opt"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        try:
            self.generator.set_state(state["generator"])
        except RuntimeError:    # a checkpoint from the other kind of device: its imagination stream cannot carry over
            self.generator.manual_seed(self.seed + 1 + int(state["updates"]))
        if self.online_mae is not None:
            if "online_mae" not in state:
                raise ValueError(f"checkpoint {path} has no online MAE state, but agent.mae_online is set")
            self.online_mae.load_state_dict(state["online_mae"])
        torch.set_rng_state(state["torch_rng"])
        self.updates, self.skipped_updates = int(state["updates"]), int(state["skipped_updates"])

    @classmethod
    def load(cls, source: str | Path | dict, device: str = "cpu", where: str = "checkpoint") -> "Learner":
        """A learner rebuilt from a checkpoint file, or from its state already read (``where`` names it in errors)."""
        if isinstance(source, dict):
            state = source
        else:
            state, where = read_checkpoint(source), str(source)
        mae = None
        if "online_mae" in state:      # agent.mae_online: rebuild the MAE the checkpoint trained (weights in restore)
            from robohorizon_nodes.sense.config import SenseConfig  # noqa: PLC0415
            from robohorizon_nodes.sense.kmv_mae import KMVMAE  # noqa: PLC0415

            mae = KMVMAE(from_dict(SenseConfig, state["online_mae"]["sense_config"], where=where))
        learner = cls(from_dict(AgentConfig, state["config"], where=where), tuple(state["feat_shape"]),
                      state["seed"], mae=mae, device=device)
        learner.restore(state, where)
        return learner


read_checkpoint = read_torch_checkpoint   # a learner checkpoint's state (graph/learner_cycle.py reads it once)
