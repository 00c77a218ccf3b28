# The one-process trainer (robohorizon_nodes/train/config.py: TrainConfig holds every default, MV-MWM's).
presets:
  # This 2-core CPU: the learner sets the pace (FINDINGS: ~0.7-1 update/s at deter 256), so fewer env steps in
  # an hour-scale run, fewer demo-only updates before RL, and smaller periodic evaluations.
  cpu:
    steps: 20000
    pretrain_updates: 200
    eval_every: 2000
    eval_episodes: 5
    checkpoint_every: 100
  # MV-MWM's schedule (the dataclass defaults), named so a run states it.
  paper: {}
  # Tests: seconds end to end.
  tiny:
    steps: 24
    train_ratio: 8
    pretrain_updates: 2
    eval_every: 12
    eval_episodes: 1
    final_eval_episodes: 2
    max_episode_steps: 8
    checkpoint_every: 2
    log_every_s: 0.5
    num_demos: 2
    mae_steps: 3
    mae_overrides: {stem_channels: [4, 8, 16, 16], width: 16, encoder_depth: 1, decoder_width: 16,
                    decoder_depth: 1, heads: 2, batch_size: 2, holdout_episodes: 1, warmup_steps: 1,
                    log_every: 1, image_every: 1000, checkpoint_every: 1000}
    agent_preset: tiny
    replay_preset: cpu
    replay_overrides: {capacity_steps: 2000, batch_size: 4, seq_len: 8, augmented_copies: 1}
    bc_hidden: [32, 32]
    bc_updates: 4
    bc_eval_every_updates: 2
