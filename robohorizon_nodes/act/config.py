"""Typed config of the Plan and Act stages (``config/agent.yaml``): RSSM, world model, actor-critic, learner.

Every default is MV-MWM's (../shared/design/MVMWM_DEFAULTS.md) unless its comment says otherwise; the
``paper`` preset is these defaults, ``cpu`` shrinks sizes for 2 cores, ``tiny`` is for tests.
"""

from __future__ import annotations

import dataclasses

from robohorizon_nodes.config import register_section

ENCODERS = ("flatten", "attention")
PRECISIONS = ("fp32", "bf16")
# key_horizon: a start imagines the steps left in its key-horizon, capped at horizon_cap (RoboHorizon, §3.5);
# fixed: every start imagines horizon_cap steps (MV-MWM's fixed H = 15; the "w/o key" ablation and the baselines).
IMAGINATIONS = ("key_horizon", "fixed")


@register_section("agent")
@dataclasses.dataclass
class AgentConfig:
    # --- RSSM (MV-MWM: deter 1024, hidden 1024, 32 x 32 discrete, ELU, LayerNorm GRU with update bias -1) ---
    deter: int = 1024
    hidden: int = 1024
    stoch: int = 32
    classes: int = 32
    gru_update_bias: float = -1.0

    # --- input encoder over the N x D KMV-MAE tokens ---
    # flatten = tokens flattened + MLP (our choice for cpu: measured faster and fits better, docs/plan.md);
    # attention = MV-MWM's Dense -> width, learned token embeddings, blocks x heads, LayerNorm, mean over tokens.
    encoder: str = "flatten"
    encoder_units: int = 1024  # flatten: MLP width (our choice: = hidden)
    encoder_layers: int = 2  # flatten: MLP depth (our choice)
    attention_width: int = 128  # MV-MWM
    attention_blocks: int = 2  # MV-MWM
    attention_heads: int = 4  # MV-MWM

    # --- heads: feature decoder, reward, actor, critic (MV-MWM: 4 x 512) ---
    head_units: int = 512
    head_layers: int = 4
    # Feature decoder = MLP to all N x D tokens (our choice: MV-MWM uses a 2-block transformer; an MLP is cheaper
    # on 2 cores and the target is the frozen features, not pixels).
    decoder_units: int = 512
    decoder_layers: int = 4

    # --- world-model loss (paper §3.4; MV-MWM: KL balance 0.8, scale 1, free nats 0.1 per element) ---
    kl_balance: float = 0.8
    kl_free_nats: float = 0.1
    kl_scale: float = 1.0  # the paper's beta
    feat_loss_scale: float = 1.0  # MSE summed over the N x D dims (MV-MWM), i.e. a unit-variance Gaussian NLL
    reward_loss_scale: float = 1.0  # MSE on symlog(reward) (MV-MWM)

    # --- actor-critic (paper §3.5; DreamerV2 / MV-MWM) ---
    # Imagine from every n-th posterior state of each sequence (MV-MWM: every one, n = 1). Our choice for cpu: 2,
    # because imagination is ~80% of an update there (measured: world-model fwd+bwd 1.1-1.6 s of a 6-7 s update
    # under load) and neighbouring starts are highly correlated.
    imag_start_stride: int = 1
    horizon_cap: int = 15  # imagination horizon = steps left in the key-horizon, capped here (paper; MV-MWM 15)
    imagination: str = "key_horizon"  # key_horizon | fixed (IMAGINATIONS above): fixed imagines horizon_cap steps
    gamma: float = 0.99
    lam: float = 0.95
    entropy_scale: float = 1e-4  # eta
    actor_min_std: float = 0.1  # truncated normal std = (max - min) * sigmoid + min (MV-MWM: 0.9 sigmoid + 0.1)
    actor_max_std: float = 1.0
    slow_target_every: int = 100  # critic target copied every N updates
    reward_norm_momentum: float = 0.99  # imagined rewards / running mean of |r|
    bc_scale: float = 1.0  # weight of -ln pi(a_e | s_t) on demo transitions (MV-MWM: 1, no schedule)

    # --- optimisation (MV-MWM: Adam eps 1e-5, clip 100, weight decay 1e-6) ---
    wm_lr: float = 3e-4
    actor_lr: float = 1e-4
    critic_lr: float = 1e-4
    adam_eps: float = 1e-5
    grad_clip: float = 100.0
    weight_decay: float = 1e-6

    # --- batches the learner expects (MV-MWM: 48 sequences x 50 steps, 12 of them demos) ---
    batch_size: int = 48
    seq_len: int = 50

    # --- the KMV-MAE during RL (MV-MWM keeps training it: one MAE update with every agent update) ---
    # True: the replay serves uint8 frames, the learner encodes the front view with the current MAE (no gradient
    # from the world model into it, as MV-MWM stops it) and steps the MAE on the batch's multi-view key-horizons;
    # the exported policy carries the encoder. Default False (features cached at insert, MAE frozen: what the cpu
    # preset needs on 2 cores, docs/plan.md); the paper preset sets True, as MV-MWM.
    mae_online: bool = False
    mae_lr: float = 3e-4  # MV-MWM (MAE Adam: eps = adam_eps, clip = grad_clip, wd = weight_decay, all MV-MWM's too)
    mae_batch_size: int = 32  # MV-MWM: 32 clips per MAE update (its clips are 4 frames; ours the MAE's `frames`)
    mae_warmup_updates: int = 2500  # MV-MWM: linear learning-rate warm-up of its MAE optimiser

    # --- proprioception (paper: none, MV-MWM: none; an option, off) ---
    # True: joint positions (7 arm + 2 finger, rad / m) and the measured finger gap (m) join the world model's
    # input embedding (and so the policy's state), from the replay's stored steps and the env's observation.
    proprio: bool = False

    # --- compute ---
    precision: str = "fp32"  # fp32 | bf16 (CPU autocast; FINDINGS: 1.3-1.9x faster, accuracy not yet checked)
    # torch.compile the world-model loss and the imagination/actor-critic losses (FINDINGS: 1.07-1.7x on the RSSM
    # loss at deter 200-512; our whole cpu update at deter 256: no gain beyond noise, first compile ~19 min under
    # load, docs/plan.md). Opt-in; a compile failure raises, it never falls back to eager.
    compile: bool = False

    def validate(self) -> None:
        for name in ("deter", "hidden", "stoch", "classes", "encoder_units", "encoder_layers", "attention_width",
                     "attention_blocks", "attention_heads", "head_units", "head_layers", "decoder_units",
                     "decoder_layers", "imag_start_stride", "horizon_cap", "slow_target_every", "batch_size", "seq_len",
                     "mae_batch_size", "mae_warmup_updates"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.encoder not in ENCODERS:
            raise ValueError(f"encoder must be one of {ENCODERS}, got {self.encoder!r}")
        if self.attention_width % self.attention_heads:
            raise ValueError(f"attention_width {self.attention_width} must divide by attention_heads")
        if self.imagination not in IMAGINATIONS:
            raise ValueError(f"imagination must be one of {IMAGINATIONS}, got {self.imagination!r}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {self.precision!r}")
        for name in ("kl_balance", "gamma", "lam", "reward_norm_momentum"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if not 0.0 < self.actor_min_std < self.actor_max_std:
            raise ValueError(f"need 0 < actor_min_std < actor_max_std, got {self.actor_min_std}, {self.actor_max_std}")
        for name in ("kl_free_nats", "kl_scale", "feat_loss_scale", "reward_loss_scale", "entropy_scale", "bc_scale",
                     "weight_decay"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("wm_lr", "actor_lr", "critic_lr", "adam_eps", "grad_clip", "mae_lr"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
