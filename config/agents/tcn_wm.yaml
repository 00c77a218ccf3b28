# TCN+WM (paper Table 1): the world model on a time-contrastive encoder (Sermanet et al. 2018, multi-view TCN) learnt
# from scratch on the demos' four views instead of an MAE (sense/tcn.py: conv stem tokens, triplet loss with the same
# moment in another camera as positive and the same camera some steps away as negative), fixed imagination horizon,
# hand-written rewards.
description: TCN+WM (time-contrastive encoder, fixed horizon, manual rewards)
sections:
  recognize:
    reward_variant: manual
  sense:
    representation: tcn
  agent:
    imagination: fixed
