# CLIP+WM (paper Table 1): the world model on a frozen pre-trained CLIP image encoder, fixed imagination horizon,
# hand-written rewards. The weights cannot be downloaded on this machine (no network): give a local TorchScript
# export of the visual tower with --agent-set sense.pretrained_checkpoint=PATH (sense/pretrained_encoder.py says what
# it must take and return); without one the run refuses to start and the table says "needs weights".
description: CLIP+WM (frozen pre-trained CLIP, fixed horizon, manual rewards)
sections:
  recognize:
    reward_variant: manual
  sense:
    representation: pretrained
    pretrained_name: clip
    pretrained_checkpoint: ""
  agent:
    imagination: fixed
