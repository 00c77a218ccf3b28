"""Typed config of the Sense stage (``config/sense.yaml``): keyframes, KMV-MAE size, masking, pretraining."""

from __future__ import annotations

import dataclasses

from robohorizon_nodes.config import register_section
from robohorizon_nodes.device_spec import check_device_spec

MASKINGS = ("view_tube", "view_random", "single_view")
SEGMENTS = ("key_horizon", "fixed_clip")
# What gives the world model its (N tokens x D) features: kmv_mae (pretrained here, the paper), tcn (a time-contrastive
# encoder trained here on the demos' views, sense/tcn.py: TCN+WM), pretrained (a frozen local checkpoint,
# sense/pretrained_encoder.py: CLIP+WM / MAE+WM, whose weights cannot be downloaded here)
REPRESENTATIONS = ("kmv_mae", "tcn", "pretrained")


@register_section("sense")
@dataclasses.dataclass
class SenseConfig:
    # --- keyframe discovery (ARM / PerAct heuristic) ---
    keyframe_vel_threshold: float = 0.1  # rad/s; "stopped" = every joint velocity within this of zero
    keyframe_stop_buffer: int = 4  # steps after a stop during which no new stop fires
    keyframe_velocity_columns: int = 0  # 0 = all joint_vel columns; 7 = arm joints only
    include_initial_horizon: bool = True  # frame 0 .. first keyframe is a key-horizon too

    # --- KMV-MAE architecture (MV-MAE of MV-MWM with view&tube masking over key-horizons) ---
    resolution: int = 64
    # four 4x4 stride-2 convs, then a 1x1 conv to `width` (widths: our choice, doubling up to the model width; not
    # stated in the paper)
    stem_channels: tuple[int, ...] = (16, 32, 64, 128)
    width: int = 128
    encoder_depth: int = 4
    decoder_width: int = 128
    decoder_depth: int = 2
    heads: int = 4
    mlp_ratio: float = 4.0
    # frames per sample (T): a key-horizon resampled to T frames (see key_horizon_batch.py), or a fixed clip of T
    frames: int = 4
    pixel_mean: tuple[float, float, float] = (0.485, 0.456, 0.406)
    pixel_std: tuple[float, float, float] = (0.229, 0.224, 0.225)

    # --- masking and sampling (ablation switches; same code) ---
    masking: str = "view_tube"  # view_tube (KMV-MAE) | view_random (MV-MAE of MV-MWM) | single_view (MWM)
    segments: str = "key_horizon"  # key_horizon | fixed_clip
    masked_views: int = 3  # views fully masked per sample (view_tube, view_random)
    kept_view_mask_ratio: float = 0.95  # fraction of the remaining view's tokens masked
    single_view_mask_ratio: float = 0.75  # MWM masks 75% of the conv features of its one camera
    reward_loss_scale: float = 1.0
    # Fraction of training batches shown as the robot sees at control time: each frame on its own, the front view
    # fully visible, the other views hidden (our choice; the paper is silent on the train/control gap). With 0
    # (the literal paper) a model trained on 1 visible token per frame reconstructs worse the *more* of the front
    # view it is shown (measured, docs/sense.md), so encode_front features would be off-distribution.
    control_batch_fraction: float = 0.25

    # --- pretraining ---
    batch_size: int = 16
    learning_rate: float = 3e-4
    weight_decay: float = 0.05
    warmup_steps: int = 100
    grad_clip: float = 1.0
    steps: int = 2000
    seed: int = 0
    # 0 = every core (torch's default). Measured on the 2-core machine: idle, 2 threads 5.75 train steps/s vs 3.34
    # on 1; next to other jobs (load 2-4) 1 thread was 3x faster than 2 -- pass --threads 1 on a shared machine
    threads: int = 0
    holdout_episodes: int = 2  # per task, never trained on; used for the PNG and reward correlation
    log_every: int = 25
    image_every: int = 250
    checkpoint_every: int = 250
    reward_source: str = "auto"  # auto: the store's reward labels (`robohorizon reward` first) | episode
    # where pretraining runs (device_spec.py): auto = CUDA when torch sees one, else the CPU; the trained model is
    # loaded on the CPU whatever this was (sense/pretrain.py)
    device: str = "auto"

    # --- the representation (REPRESENTATIONS above; the results table's encoder column) ---
    representation: str = "kmv_mae"
    pretrained_name: str = "pretrained"  # pretrained: what the checkpoint is (clip, mae), for the run record and tables
    pretrained_checkpoint: str = ""  # pretrained: a local TorchScript file (none can be downloaded here)
    # tcn: triplet margin on L2-normalised embeddings (FaceNet's and TCN's alpha = 0.2, Sermanet et al. 2018)
    tcn_margin: float = 0.2
    # tcn: a negative is the anchor's camera at least this many steps away (our choice: ~0.3 s at 30 Hz; TCN draws
    # negatives from outside a "positive range" of the anchor's time)
    tcn_negative_gap: int = 10

    @property
    def tokens_per_side(self) -> int:
        return self.resolution // 16

    @property
    def tokens_per_view(self) -> int:
        return self.tokens_per_side ** 2

    def validate(self) -> None:
        if self.resolution % 16:
            raise ValueError(f"resolution must be a multiple of 16 (four stride-2 convs), got {self.resolution}")
        if len(self.stem_channels) != 4:
            raise ValueError(f"stem_channels must list 4 conv widths, got {self.stem_channels}")
        if self.masking not in MASKINGS:
            raise ValueError(f"masking must be one of {MASKINGS}, got {self.masking!r}")
        if self.segments not in SEGMENTS:
            raise ValueError(f"segments must be one of {SEGMENTS}, got {self.segments!r}")
        if not 0 <= self.masked_views <= 3:
            raise ValueError(f"masked_views must be 0..3 (one view stays visible), got {self.masked_views}")
        for name in ("kept_view_mask_ratio", "single_view_mask_ratio"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {getattr(self, name)}")
        if not 0.0 <= self.control_batch_fraction <= 1.0:
            raise ValueError(f"control_batch_fraction must be in [0, 1], got {self.control_batch_fraction}")
        if self.width % self.heads or self.decoder_width % self.heads:
            raise ValueError(f"width {self.width} and decoder_width {self.decoder_width} must divide by heads")
        if self.threads < 0:
            raise ValueError(f"threads must be >= 0 (0 = every core), got {self.threads}")
        if self.frames < 1:
            raise ValueError("frames must be >= 1")
        if self.representation not in REPRESENTATIONS:
            raise ValueError(f"representation must be one of {REPRESENTATIONS}, got {self.representation!r}")
        if self.tcn_margin <= 0 or self.tcn_negative_gap < 1:
            raise ValueError(f"tcn_margin must be > 0 and tcn_negative_gap >= 1, got {self.tcn_margin}, "
                             f"{self.tcn_negative_gap}")
        check_device_spec(self.device)
        if self.reward_source not in ("auto", "episode"):
            raise ValueError(f"reward_source must be auto or episode, got {self.reward_source!r}")
