# Replay (robohorizon_nodes/data/replay_config.py: ReplayConfig holds every default and where it comes from).
presets:
  # An hour-long run on 2 cores: ~20 KB of fp16 features + 12 KB of front frame per step (4 crop copies + clean,
  # 16 tokens x 128), so 100,000 steps = 3.2 GB on disk, memory-mapped; only the front view is kept since the
  # cpu preset's MAE stays frozen. Batch 16 x 50 (the learner benchmark's batch), 1:3 demo:online as MV-MWM.
  cpu:
    capacity_steps: 100000
    batch_size: 16
    stored_views: [front]
    samples_per_insert: 1.0        # 16 sequences per update every 16 env steps (MV-MWM's update every 16 steps)
    error_buffer: 16000.0          # 1,000 updates x 16 sequences of slack below (the learner may run ahead)
    # The graph's actors follow the learner's ratio: on 2 cores two free-running actors took the CPU and collected
    # ~33 env steps/s against the learner's 0.25 updates/s (a 1:130 ratio instead of 1:16; measured 2026-12-15).
    # They may lead by 800 env steps (800 x 1.0 sequences), then pause at the next episode until the learner samples.
    rate_limit_inserts: true
    insert_error_buffer: 800.0
  # MV-MWM's sizes are the dataclass defaults (2e6 steps, 48 x 50 = 12 demo + 36 online, all four views kept so
  # the MAE can keep training online as in MV-MWM); the paper preset sets only the resolution.
  paper:
    resolution: 96                 # sense/sim paper presets (96 px)
