# Plan + Act stages: RSSM world model, actor-critic, learner (robohorizon_nodes/act/config.py: AgentConfig, which
# extends the world model's fields in robohorizon_nodes/plan/config.py: WorldModelConfig).
# Defaults live in the dataclass (MV-MWM's settings, each with its source); presets override them.
presets:
  # MV-MWM's sizes (../shared/design/MVMWM_DEFAULTS.md): deter/hidden 1024, 4 x 512 heads, lr 3e-4 / 1e-4,
  # 48 x 50 batches. = the dataclass defaults, spelled out where the paper's numbers matter.
  paper:
    deter: 1024
    hidden: 1024
    head_units: 512
    head_layers: 4
    encoder: attention            # MV-MWM's input over the MAE tokens
    decoder_units: 512
    decoder_layers: 4
    wm_lr: 3.0e-4
    actor_lr: 1.0e-4
    critic_lr: 1.0e-4
    batch_size: 48
    seq_len: 50
    mae_online: true              # MV-MWM keeps training its MAE during RL (one MAE update per agent update)
  # Learns on 2 CPU cores: see benchmarks/learner_speed.py and docs/plan.md for the measured updates/s.
  cpu:
    deter: 256
    hidden: 256
    encoder: flatten
    encoder_units: 256
    encoder_layers: 1
    head_units: 256
    head_layers: 2
    decoder_units: 256
    decoder_layers: 2
    imag_start_stride: 2          # imagination from every 2nd posterior state (400 starts per 16 x 50 batch)
    mae_online: false             # features cached at insert, MAE frozen (re-encoding a batch costs seconds here)
    batch_size: 16
    seq_len: 50
  # Unit tests: seconds per hundred updates.
  tiny:
    deter: 32
    hidden: 32
    stoch: 4
    classes: 4
    encoder: flatten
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
    mae_online: false
    mae_batch_size: 4
    mae_warmup_updates: 1
