"""Plan (paper §3.4): the RSSM world model on frozen KMV-MAE features; no ROS imports.

Map of the package:
    config.py       WorldModelConfig: the world model's fields of the ``agent`` section (act/config.py extends it)
    rssm.py         the networks: MLPs, the LayerNorm GRU, discrete latents, the RSSM, the encoder over frozen tokens
    world_model.py  the world model with its loss: encoder -> RSSM -> feature decoder + reward head

Imports run one way: config <- rssm <- world_model; nothing here imports act/.
"""
