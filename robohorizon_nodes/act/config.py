"""Typed config of the Plan and Act stages (``config/agent.yaml``): the world model's fields (plan/config.py
``WorldModelConfig``, which this section extends), actor-critic, learner.

Every default is MV-MWM's (../shared/design/MVMWM_DEFAULTS.md) unless its comment says otherwise; the
``paper`` preset is these defaults, ``cpu`` shrinks sizes for 2 cores, ``tiny`` is for tests.
"""

from __future__ import annotations

import dataclasses

from robohorizon_nodes.config import register_section, require
from robohorizon_nodes.plan.config import WorldModelConfig

PRECISIONS = ("fp32", "bf16")
# key_horizon: a start imagines the steps left in its key-horizon, capped at horizon_cap (RoboHorizon, §3.5);
# fixed: every start imagines horizon_cap steps (MV-MWM's fixed H = 15; the "w/o key" ablation and the baselines).
IMAGINATIONS = ("key_horizon", "fixed")
# all: imagination starts from every batch row's posterior states (MV-MWM); demo: from the demo rows' only.
IMAG_STARTS = ("all", "demo")


@register_section("agent")
@dataclasses.dataclass
class AgentConfig(WorldModelConfig):
    # --- actor-critic (paper §3.5; DreamerV2 / MV-MWM) ---
    # Imagine from every n-th posterior state of each sequence (MV-MWM: every one, n = 1). Our choice for cpu: 2,
    # because imagination is ~80% of an update there (measured: world-model fwd+bwd 1.1-1.6 s of a 6-7 s update
    # under load) and neighbouring starts are highly correlated.
    imag_start_stride: int = 1
    horizon_cap: int = 15  # imagination horizon = steps left in the key-horizon, capped here (paper; MV-MWM 15)
    imagination: str = "key_horizon"  # key_horizon | fixed (IMAGINATIONS above): fixed imagines horizon_cap steps
    # all: the actor's imagination term starts from every row of the batch (MV-MWM); demo: from the demo rows only
    # (a batch without demo rows then starts from all of them). Why it is here: after the demo-only updates,
    # updating the actor on mixed batches costs success where the same number of demo-only updates does not, and
    # cutting the imagination term on those batches removes most of the cost; this knob keeps the term but starts
    # it only in the expert's states. Measured (docs/train.md "where failed episodes end", phone_on_base, 8,000 env
    # steps after the 2,500-update one-cycle, 50 held-out seeds, two seeds): 56% / 36% against 40% / 30% from every
    # row (7 seeds lost, 18 gained, p = 0.04), level with the cycle it started from and with BC alone; 40% / 46% at
    # 16,000 (level again). Default all (MV-MWM's) until a run shows it above them.
    imag_starts: str = "all"
    gamma: float = 0.99
    lam: float = 0.95
    entropy_scale: float = 1e-4  # eta
    actor_min_std: float = 0.1  # truncated normal std = (max - min) * sigmoid + min (MV-MWM: 0.9 sigmoid + 0.1)
    actor_max_std: float = 1.0
    slow_target_every: int = 100  # critic target copied every N updates
    reward_norm_momentum: float = 0.99  # imagined rewards / running mean of |r|
    # True: the actor's imagination term is -R / max(1, S), S a running mean (decay return_norm_decay) of the
    # spread between the 5th and 95th percentile of the imagined lambda-returns (DreamerV3's return
    # normalisation); the critic still regresses the raw returns. Default False: MV-MWM's -R. Why it is here:
    # on demos alone the imagined return climbs 12 -> 45 over 1,500 updates while the BC term keeps its weight,
    # and success falls with it (docs/train.md).
    return_norm: bool = False
    return_norm_decay: float = 0.99  # DreamerV3's
    # Weight of -ln pi(a_e | s_t) on demo transitions (MV-MWM: 1, no schedule). Measured with actor_obs and
    # feat_standardize, 1,000 demo-only updates, 50 held-out seeds, two training seeds (docs/train.md): 10 gives
    # 34% / 20% success against 10% / 8% at 1 (22% / 18% on a second encoder), and it holds at 18-20% to 2,000
    # updates where 1 falls to 2% by 1,500; the default stays MV-MWM's until a run with env steps measures it.
    # launch_scripts/run.sh and every joint row that met a target use 1000, where the imagination term is 0.2-0.35%
    # of the actor's gradient (benchmarks/actor_grad_mix.py on stack_wine's and put_item_in_drawer's front + wrist
    # runs: norm 10-21 against BC's 5-6, near orthogonal; 19-32% at 10): that actor trains as BC alone does, which
    # is why those rows sit at BC alone's level. 8,000 env steps at 10 or 1 after 16,000 at 1000 (stack_wine, two
    # seeds, actor_lr 1e-5): level with 1000 (10 seeds lost / 7 gained; 12 / 16), the actor moving 0.25-0.40% of
    # its weights; at 1 with actor_lr 1e-4, 62% / 72% against 1000's 52% / 70% (8 / 14) and BC alone's 62% / 50%
    # (9 / 20, p = 0.061), and 8,000 env steps later 64% / 54% (14 / 17 against BC alone): no gain, so the default
    # stays (docs/train.md "env steps after the 2,500-update cycle with the wrist camera").
    bc_scale: float = 1.0
    # The BC term's density: True = the truncated normal's own (MV-MWM's actor distribution, with -log Z); False =
    # the untruncated normal's, as the BC baseline. The expert's gripper is always at a bound (+-1) and its xyz
    # often is. Measured on frozen tokens (an actor refitted by BC alone, 2,500 updates, 50 held-out seeds,
    # phone_on_base, docs/train.md "what limits the agent's actor"), two fit seeds: without -log Z grasp 78% / 74%
    # and success 22% / 38%, against 38% / 52% and 12% / 18% with it.
    bc_truncated_nll: bool = True
    # True: the actor reads the front tokens as the encoder reads them (standardised with feat_standardize) and
    # the previous action's xyz beside the state (act/actor_input.py; in imagination the decoder's tokens, which
    # are in the same units). Default False: MV-MWM's actor reads the state alone.
    actor_obs: bool = False
    # False: the actor reads the observation input alone (tokens + previous xyz, as the BC baseline; so it implies
    # actor_obs's input), not the state. Why it is here: with the imagination term weighted ~1/1000 the joint actor on
    # state + tokens + previous xyz sits 6-16 points under BC alone at 1,500 demo-only updates, and refits on the
    # state alone reach 6-12% against 22-38% on the tokens (docs/train.md). Measured (bc_scale 1000, 50 held-out
    # seeds, two training seeds): without the state 2% / 0% at 1,000 demo-only updates and 4% / 2% at 1,500, against
    # 14% / 40% with it at 1,000 (BC NLL -1.7 against -3.0); with actor_lr 1e-3 it fits to -2.9 and still gets 2%
    # (one seed); on actor_cycle_updates' one-cycle it gets 42% / 36% (with the state 24% / 40%). Default True:
    # MV-MWM's actor reads the state.
    actor_state: bool = True

    # --- optimisation (MV-MWM: Adam eps 1e-5, clip 100, weight decay 1e-6) ---
    # The learner builds all three optimisers, so the world model's learning rate stays beside the others.
    wm_lr: float = 3e-4
    actor_lr: float = 1e-4  # MV-MWM; 1e-3 measured no better on demos alone (docs/train.md: 0% both, 500 updates)
    # 0: the actor's learning rate is actor_lr throughout (MV-MWM). N > 0: over its first N updates it follows the
    # BC baseline's one-cycle shape (act/lr_schedule.py: a rise to actor_cycle_lr over 30%, a cosine fall to
    # actor_cycle_lr / 1e4 at N), then actor_lr again. Measured (docs/train.md "the actor's learning-rate
    # schedule": phone_on_base, bc_scale 1000, 1,000 demo-only updates, 50 held-out seeds, two training seeds): on
    # the observation input alone (actor_state false) 42% / 36% against 2% / 0% at constant 1e-4 (and 2% at
    # constant 1e-3, one seed), BC alone's level; with the state 24% / 40% against 14% / 40%. Default 0 (MV-MWM's
    # constant rate); launch_scripts/run.sh sets it to its demo-only updates.
    actor_cycle_updates: int = 0
    actor_cycle_lr: float = 1e-3  # the cycle's peak (the BC baseline's learning_rate)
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

    # --- compute ---
    precision: str = "fp32"  # fp32 | bf16 (CPU autocast; FINDINGS: 1.3-1.9x faster, accuracy not yet checked)
    # torch.compile the world-model loss and the imagination/actor-critic losses (FINDINGS: 1.07-1.7x on the RSSM
    # loss at deter 200-512; our whole cpu update at deter 256: no gain beyond noise, first compile ~19 min under
    # load, docs/plan.md). Opt-in; a compile failure raises, it never falls back to eager.
    compile: bool = False

    @property
    def actor_reads_obs(self) -> bool:
        """Whether the actor's input holds the observation (act/actor_input.py): actor_obs, or no state to read."""
        return self.actor_obs or not self.actor_state

    def validate(self) -> None:
        super().validate()
        require(self, ("imag_start_stride", "horizon_cap", "slow_target_every", "batch_size", "seq_len",
                       "mae_batch_size", "mae_warmup_updates"), at_least=1)
        if self.imagination not in IMAGINATIONS:
            raise ValueError(f"imagination must be one of {IMAGINATIONS}, got {self.imagination!r}")
        if self.imag_starts not in IMAG_STARTS:
            raise ValueError(f"imag_starts must be one of {IMAG_STARTS}, got {self.imag_starts!r}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {self.precision!r}")
        require(self, ("gamma", "lam", "reward_norm_momentum"), within=(0, 1))
        if not 0.0 < self.actor_min_std < self.actor_max_std:
            raise ValueError(f"need 0 < actor_min_std < actor_max_std, got {self.actor_min_std}, {self.actor_max_std}")
        require(self, ("entropy_scale", "bc_scale", "weight_decay"), at_least=0)
        require(self, ("wm_lr", "actor_lr", "actor_cycle_lr", "critic_lr", "adam_eps", "grad_clip", "mae_lr"),
                above=0)
        require(self, ("actor_cycle_updates",), at_least=0)
