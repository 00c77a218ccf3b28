# RoboHorizon, the full agent (paper §3): the Recognize stage's gated staged reward program (the offline plan
# compiler by default; a real LLM with recognize.backend=openai), KMV-MAE on key-horizons with view&tube masking,
# imagination as long as each key-horizon. No overrides: the section presets as they are.
description: RoboHorizon (full)
sections: {}
