"""The policy at control time: frozen features of the front view (N, D) -> action in sim units, with the RSSM's
recurrent state and the previous action kept between calls (``reset()`` at every episode start).

Each step is the learner's posterior step: s_t ~ q(s_t | s_{t-1}, a_{t-1}, z_t), then a_t from pi(. | s_t).
Eval (explore=False) is deterministic: the latent's and the actor's modes. Explore samples both.

With agent.mae_online the policy also holds the KMV-MAE's front encoder (built from ``mae_cfg``, its weights from
the bundle's ``mae.*``): ``policy.front_encoder`` is the FrontEncoder the collector must encode with, so the policy
acts on the encoder the world model was trained on. With agent.proprio, ``act`` takes the step's proprioception.
"""

from __future__ import annotations

import hashlib
import io

import numpy as np
import torch
from torch import nn

from robohorizon_nodes.act.actor_input import actor_input, actor_input_dim, observed
from robohorizon_nodes.act.behavior import Actor
from robohorizon_nodes.act.config import AgentConfig
from robohorizon_nodes.data.action_space import ACTION_DIM, as_replayed, to_sim
from robohorizon_nodes.data.episode import PROPRIO_DIM
from robohorizon_nodes.plan.rssm import RSSM, embed_dim, embed_observation, make_encoder


class Policy:
    """mae_cfg: the KMV-MAE's SenseConfig, required with agent.mae_online (the bundle's ``mae_config``)."""

    def __init__(self, cfg: AgentConfig, feat_shape: tuple[int, int], max_delta_m: float, seed: int = 0,
                 mae_cfg=None):
        if not max_delta_m > 0:
            raise ValueError(f"max_delta_m must be > 0, got {max_delta_m}")
        self.cfg = cfg
        self.feat_shape = (int(feat_shape[0]), int(feat_shape[1]))
        self.max_delta_m = float(max_delta_m)
        encoder = make_encoder(cfg, *self.feat_shape)
        rssm = RSSM(cfg, embed_dim(cfg, encoder), ACTION_DIM)
        actor = Actor(cfg, actor_input_dim(rssm.feature_dim, self.feat_shape, cfg), ACTION_DIM)
        self.nets = nn.ModuleDict({"encoder": encoder, "rssm": rssm, "actor": actor})
        self.front_encoder = None
        if cfg.mae_online:
            from robohorizon_nodes.sense.front_encoder import FrontEncoder  # noqa: PLC0415
            from robohorizon_nodes.sense.kmv_mae import KMVMAE  # noqa: PLC0415

            if mae_cfg is None:
                raise ValueError("mae_cfg: agent.mae_online needs the KMV-MAE's SenseConfig (the policy encodes)")
            self.nets["mae"] = KMVMAE(mae_cfg).drop_decoder()   # the bundle carries the front encoder alone
            self.front_encoder = FrontEncoder(self.nets["mae"], spec="policy bundle (online MAE)")
            if self.front_encoder.feat_shape != self.feat_shape:
                raise ValueError(f"mae_cfg: encodes {self.front_encoder.feat_shape}, policy feat_shape "
                                 f"{self.feat_shape}")
        self.nets.eval().requires_grad_(False)
        self.generator = torch.Generator().manual_seed(int(seed))
        self.version: int | None = None
        self.reset()

    def load_weights(self, bundle: dict) -> None:
        """Load a ``Learner.export_policy()`` bundle; ValueError if its sha256 or feat_shape does not match."""
        weights = bundle["weights"]
        digest = hashlib.sha256(weights).hexdigest()
        if digest != bundle["sha256"]:
            raise ValueError(f"policy weights sha256 {digest} != bundle sha256 {bundle['sha256']}")
        if tuple(bundle.get("feat_shape", self.feat_shape)) != self.feat_shape:
            raise ValueError(f"bundle feat_shape {bundle['feat_shape']} != policy feat_shape {self.feat_shape}")
        state = torch.load(io.BytesIO(weights), map_location="cpu", weights_only=True)
        expected = set(self.nets.state_dict())
        if set(state) != expected:
            raise ValueError(f"policy weights: keys differ from this policy's (agent.mae_online "
                             f"{self.cfg.mae_online}): missing {sorted(expected - set(state))[:4]}, unexpected "
                             f"{sorted(set(state) - expected)[:4]}")
        self.nets.load_state_dict(state)
        self.version = int(bundle["version"])

    def reset(self) -> None:
        self.state = self.nets["rssm"].initial(1)
        self.prev_action = torch.zeros(1, ACTION_DIM)  # the batch's action at is_first is zeros too

    @property
    def uses_proprio(self) -> bool:
        return bool(self.cfg.proprio)

    @torch.no_grad()
    def act(self, feat: np.ndarray, explore: bool, proprio: np.ndarray | None = None) -> np.ndarray:
        """feat (N, D) float32 [, proprio (PROPRIO_DIM,) with agent.proprio] -> (4,) float32 action in sim units
        (always within the driver's limits)."""
        feat = np.asarray(feat, dtype=np.float32)
        if feat.shape != self.feat_shape:
            raise ValueError(f"feat must be {self.feat_shape}, got {feat.shape}")
        if not np.isfinite(feat).all():
            raise ValueError("feat holds NaN or inf")
        proprio_in = None
        if self.cfg.proprio:
            if proprio is None or np.shape(proprio) != (PROPRIO_DIM,) or not np.isfinite(proprio).all():
                raise ValueError(f"proprio: agent.proprio needs a finite ({PROPRIO_DIM},) vector, got "
                                 f"{None if proprio is None else np.shape(proprio)}")
            proprio_in = torch.as_tensor(np.asarray(proprio, np.float32))[None]
        feat_t = torch.from_numpy(feat)[None]
        embed = embed_observation(self.nets["encoder"], feat_t, proprio_in)
        # Evaluation takes the posterior's mode where DreamerV2 samples it; sampling measured no better (docs/train.md:
        # 0% and 4% grasps against 0% and 2% on 50 held-out seeds).
        self.state, _ = self.nets["rssm"].obs_step(self.state, self.prev_action, embed, self.generator, sample=explore)
        obs = observed(self.nets["encoder"], feat_t, self.prev_action) if self.cfg.actor_reads_obs else None
        dist = self.nets["actor"](actor_input(RSSM.features(self.state), obs, self.cfg.actor_state))
        action = dist.rsample(self.generator) if explore else dist.mode()
        # The next posterior step gets the action as the replay serves it to the learner, not the actor's raw
        # output: the RSSM was trained on those.
        self.prev_action = torch.from_numpy(as_replayed(action[0].numpy(), self.max_delta_m))[None]
        return to_sim(action[0].numpy(), self.max_delta_m)
