# Plan + Act stages: RSSM world model, actor-critic, learner (robohorizon_nodes/act/config.py: AgentConfig, which
# extends the world model's fields in robohorizon_nodes/plan/config.py: WorldModelConfig).
# Defaults live in the dataclass (MV-MWM's settings, each with its source); presets override them.
presets:
  # MV-MWM's sizes (../shared/design/MVMWM_DEFAULTS.md: deter/hidden 1024, 4 x 512 heads, lr 3e-4 / 1e-4, 48 x 50
  # batches) are the dataclass defaults; this preset sets only where MV-MWM's run differs from them.
  paper:
    encoder: attention            # MV-MWM's input over the MAE tokens
    mae_online: true              # MV-MWM keeps training its MAE during RL (one MAE update per agent update)
  # Learns on 2 CPU cores: see benchmarks/learner_speed.py and docs/plan.md for the measured updates/s.
  cpu:
    deter: 256
    hidden: 256
    encoder_units: 256
    encoder_layers: 1
    head_units: 256
    head_layers: 2
    decoder_units: 256
    decoder_layers: 2
    imag_start_stride: 2          # imagination from every 2nd posterior state (400 starts per 16 x 50 batch)
    batch_size: 16                # (mae_online stays off, the default: re-encoding a batch costs seconds here)
  # Unit tests: seconds per hundred updates.
  tiny:
    deter: 32
    hidden: 32
    stoch: 4
    classes: 4
    encoder_units: 32
    encoder_layers: 1
    attention_width: 16
    attention_blocks: 1
    attention_heads: 2
    head_units: 32
    head_layers: 1
    decoder_units: 32
    decoder_layers: 1
    horizon_cap: 5
    batch_size: 4
    seq_len: 8
    mae_batch_size: 4
    mae_warmup_updates: 1
