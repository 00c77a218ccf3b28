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
  # MV-MWM's schedule (the dataclass defaults), named so a run states it, with the paper presets of the agent
  # (MV-MWM's sizes, the MAE trained online; the graph's learner asks for its frame batches in parts), the replay
  # (96 px, every view stored: the online MAE's multi-view batches) and the KMV-MAE pretrained when --mae is absent.
  paper:
    agent_preset: paper
    replay_preset: paper
    mae_preset: paper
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
    graph_publish_every: 2
    log_every_s: 0.5
    num_demos: 3                   # the sense preset holds 2 out
    mae_steps: 3
    agent_preset: tiny
    bc_preset: tiny
    bc_updates: 4
    bc_eval_every_updates: 2
