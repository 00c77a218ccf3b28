# MV-MWM (Seo et al. 2023), the main baseline: robohorizon_wo_key with the hand-written shaped rewards instead of the
# LLM/compiler program, i.e. multi-view MAE on fixed clips, fixed imagination horizon, manual RLBench-style rewards.
# Add --agent-set recognize.reward_variant=stepwise for the paper's "SPA-driven baseline + LLM stepwise reward".
description: MV-MWM (MV-MAE, fixed horizon, manual rewards)
sections:
  recognize:
    reward_variant: manual
  sense:
    masking: view_random
    segments: fixed_clip
  agent:
    imagination: fixed
