# RoboHorizon w/o key (paper §4 ablation: "uses the MV-MWM method for world model construction"): the LLM/compiler
# rewards stay, key-horizon learning goes. The MAE is MV-MWM's MV-MAE (random view masking drawn per frame on
# fixed-length clips instead of view&tube masking on key-horizons), and every imagination start rolls out the fixed
# horizon_cap steps (MV-MWM's H = 15) instead of the steps left in its key-horizon.
description: RoboHorizon w/o key (MV-MAE, fixed clips, fixed imagination horizon)
sections:
  sense:
    masking: view_random
    segments: fixed_clip
  agent:
    imagination: fixed
