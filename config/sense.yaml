# Sense stage: keyframe discovery + KMV-MAE (robohorizon_nodes/sense/config.py: SenseConfig). Paper §3.3.
defaults:
  # Keyframes: ARM / PerAct heuristic.
  keyframe_vel_threshold: 0.1      # rad/s; "stopped" = every joint velocity within this of zero
  keyframe_stop_buffer: 4          # steps after a stop during which no new stop fires
  keyframe_velocity_columns: 0     # 0 = all joint_vel columns; 7 = arm joints only
  include_initial_horizon: true    # frame 0 .. first keyframe is a key-horizon too

  # KMV-MAE (MV-MAE of MV-MWM with view&tube masking over key-horizons).
  resolution: 64
  stem_channels: [16, 32, 64, 128] # four 4x4 stride-2 convs, then a 1x1 conv to `width` (widths: our choice,
                                   # doubling up to the model width; not stated in the paper)
  width: 128
  encoder_depth: 4
  decoder_width: 128
  decoder_depth: 2
  heads: 4
  mlp_ratio: 4.0
  frames: 4                        # T: each key-horizon resampled to T frames (see key_horizon_batch.py)
  pixel_mean: [0.485, 0.456, 0.406]
  pixel_std: [0.229, 0.224, 0.225]
  masking: view_tube               # view_tube | view_random | single_view
  segments: key_horizon            # key_horizon | fixed_clip
  masked_views: 3
  kept_view_mask_ratio: 0.95
  single_view_mask_ratio: 0.75
  reward_loss_scale: 1.0
  control_batch_fraction: 0.25     # batches cut into single frames, front view fully visible, other views hidden
                                   # (the control setting of encode_front); 0 = the literal paper. Our choice:
                                   # see docs/sense.md for the measured train/control gap it closes.

  # Pretraining.
  batch_size: 16
  learning_rate: 3.0e-4
  weight_decay: 0.05
  warmup_steps: 100
  grad_clip: 1.0
  steps: 2000
  seed: 0
  threads: 0                       # 0 = every core (torch's default). Measured on the 2-core machine: idle, 2 threads
                                   # 5.75 train steps/s vs 3.34 on 1; next to other jobs (load 2-4) 1 thread was
                                   # 3x faster than 2 -- pass --threads 1 on a shared machine
  holdout_episodes: 2
  log_every: 25
  image_every: 250
  checkpoint_every: 250
  reward_source: auto

presets:
  # Small enough to pretrain on 2 CPU cores in minutes (D=128, 4/2 layers, 64 px, T=4, batch 16): 2.5 train
  # steps/s on 1 thread, 0.75 on 2 threads, with the shared machine at load ~2-4 (benchmarks/kmv_mae_speed.py,
  # 2026-12-12); 2000 steps took 20 min of wall time next to other jobs.
  cpu: {}
  # The paper: 8-layer ViT encoder, 6-layer decoder, width 256; MV-MWM's 96x96 RLBench images.
  paper:
    resolution: 96
    stem_channels: [32, 64, 128, 256]
    width: 256
    encoder_depth: 8
    decoder_width: 256
    decoder_depth: 6
    heads: 8                       # not stated in the paper: 32 channels per head
    frames: 8                      # not stated: key-horizons resampled to 8 frames
    batch_size: 32
    steps: 100000
    log_every: 100
    image_every: 5000
    checkpoint_every: 5000
  # Ablations (same code; combine with a size via overrides, e.g. --preset mvmae --set width=256):
  # MV-MAE as in MV-MWM: random view masking drawn per frame, fixed clips instead of key-horizons.
  mvmae:
    masking: view_random
    segments: fixed_clip
  # Single-view MAE as in MWM: the front camera only, 75% of its conv features masked, single frames.
  mwm:
    masking: single_view
    segments: fixed_clip
    frames: 1
    control_batch_fraction: 0.0    # one camera: a control batch would be an unmasked (identity) batch
  # KMV-MAE masking but fixed-length clips instead of key-horizons.
  fixed_clip:
    segments: fixed_clip
