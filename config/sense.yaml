# Sense stage: keyframe discovery + KMV-MAE. Paper §3.3. Presets only: every default, with its reason, is a
# field of SenseConfig (robohorizon_nodes/sense/config.py); a preset overrides some of them.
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
