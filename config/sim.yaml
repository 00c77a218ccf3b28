# PyBullet simulator presets. Every default, with its reason, is a field of SimConfig
# (robohorizon_nodes/sim/config.py); a preset overrides some of them.
presets:
  cpu: {}                          # the defaults (64 px)
  paper:
    # MV-MWM (Seo et al. 2023) renders RLBench cameras at 96x96 (its configs.yaml: render_size [96, 96],
    # mae img_h_size/img_w_size 96); the RoboHorizon paper keeps MV-MWM's settings unless stated otherwise.
    resolution: 96
