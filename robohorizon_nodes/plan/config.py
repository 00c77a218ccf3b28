"""Typed config of the Plan stage: the world model's RSSM, input encoder, feature decoder, reward head and loss.

Not a config section of its own: the ``agent`` section (act/config.py ``AgentConfig``) extends it, so
``config/agent.yaml`` and every stored agent config stay one flat mapping. Every default is MV-MWM's
(../shared/design/MVMWM_DEFAULTS.md) unless its comment says otherwise.
"""

from __future__ import annotations

import dataclasses

from robohorizon_nodes.config import require

ENCODERS = ("flatten", "attention")


@dataclasses.dataclass
class WorldModelConfig:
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
    # True: the encoder standardises each token dimension by running moments of every training batch (buffers
    # exported with its weights) and the decoder reconstructs the standardised tokens. MV-MWM feeds its MAE's
    # tokens raw (False); the cpu KMV-MAE's (750 steps) per-dimension std spans 0.12-1.38 around means of up to
    # 3.1, and the BC baseline standardises them the same way (docs/train.md).
    feat_standardize: bool = False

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

    # --- proprioception (paper: none, MV-MWM: none; an option, off) ---
    # True: joint positions (7 arm + 2 finger, rad / m) and the measured finger gap (m) join the world model's
    # input embedding (and so the policy's state), from the replay's stored steps and the env's observation.
    proprio: bool = False

    def validate(self) -> None:
        require(self, ("deter", "hidden", "stoch", "classes", "encoder_units", "encoder_layers", "attention_width",
                       "attention_blocks", "attention_heads", "head_units", "head_layers", "decoder_units",
                       "decoder_layers"), at_least=1)
        if self.encoder not in ENCODERS:
            raise ValueError(f"encoder must be one of {ENCODERS}, got {self.encoder!r}")
        if self.attention_width % self.attention_heads:
            raise ValueError(f"attention_width {self.attention_width} must divide by attention_heads")
        require(self, ("kl_balance",), within=(0, 1))
        require(self, ("kl_free_nats", "kl_scale", "feat_loss_scale", "reward_loss_scale"), at_least=0)
