# RoboHorizon w/o LLM (paper §4 ablation): everything of the full agent but the rewards, which are the hand-written
# MV-MWM-style shaped rewards (config/rewards/manual/<task>.py) instead of the Recognize stage's staged program:
# it measures what the LLM-generated reward structure adds.
description: RoboHorizon w/o LLM (manual rewards)
sections:
  recognize:
    reward_variant: manual
