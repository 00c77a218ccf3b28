# MWM (Seo et al. 2022): a single-view masked world model. The MAE sees the front camera only (75% of its conv
# features masked, single frames, no control batches: with one camera they would be unmasked), then MV-MWM's fixed
# imagination horizon and the hand-written rewards, as the paper runs its SPA-driven baselines.
description: MWM (single-view MAE, fixed horizon, manual rewards)
sections:
  recognize:
    reward_variant: manual
  sense:
    masking: single_view
    segments: fixed_clip
    frames: 1
    control_batch_fraction: 0.0
  agent:
    imagination: fixed
