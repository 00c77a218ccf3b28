"""The policy at control time: frozen features of the front view (N, D) -> action in sim units, with the RSSM's
recurrent state and the previous action kept between calls (``reset()`` at every episode start).

Each step is the learner's posterior step: s_t ~ q(s_t | s_{t-1}, a_{t-1}, z_t), then a_t from pi(. | s_t).
Eval (explore=False) is deterministic: the latent's and the actor's modes. Explore samples both.
"""

from __future__ import annotations

import hashlib
import io

import numpy as np
import torch
from torch import nn

from robohorizon_nodes.act.action_space import ACTION_DIM, to_sim
from robohorizon_nodes.act.behavior import Actor
from robohorizon_nodes.act.config import AgentConfig
from robohorizon_nodes.plan.rssm import RSSM, make_encoder


class Policy:
    def __init__(self, cfg: AgentConfig, feat_shape: tuple[int, int], max_delta_m: float, seed: int = 0):
        if not max_delta_m > 0:
            raise ValueError(f"max_delta_m must be > 0, got {max_delta_m}")
        self.cfg = cfg
        self.feat_shape = (int(feat_shape[0]), int(feat_shape[1]))
        self.max_delta_m = float(max_delta_m)
        encoder = make_encoder(cfg, *self.feat_shape)
        rssm = RSSM(cfg, encoder.out_dim, ACTION_DIM)
        self.nets = nn.ModuleDict({"encoder": encoder, "rssm": rssm, "actor": Actor(cfg, rssm.feature_dim, ACTION_DIM)})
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
        self.nets.load_state_dict(state)
        self.version = int(bundle["version"])

    def reset(self) -> None:
        self.state = self.nets["rssm"].initial(1)
        self.prev_action = torch.zeros(1, ACTION_DIM)  # the batch's action at is_first is zeros too

    @torch.no_grad()
    def act(self, feat: np.ndarray, explore: bool) -> np.ndarray:
        """feat (N, D) float32 -> (4,) float32 action in sim units (always within the driver's limits)."""
        feat = np.asarray(feat, dtype=np.float32)
        if feat.shape != self.feat_shape:
            raise ValueError(f"feat must be {self.feat_shape}, got {feat.shape}")
        if not np.isfinite(feat).all():
            raise ValueError("feat holds NaN or inf")
        embed = self.nets["encoder"](torch.from_numpy(feat)[None])
        self.state, _ = self.nets["rssm"].obs_step(self.state, self.prev_action, embed, self.generator, sample=explore)
        dist = self.nets["actor"](RSSM.features(self.state))
        action = dist.rsample(self.generator) if explore else dist.mode()
        self.prev_action = action
        return to_sim(action[0].numpy(), self.max_delta_m)
