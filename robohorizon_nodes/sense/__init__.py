"""Sense (paper §3.3): keyframe discovery, key-horizons and the KMV-MAE multi-view representation; no ROS imports.

Map of the package:
    config.py              the ``sense`` config section: keyframes, KMV-MAE size, masking, pretraining
    keyframes.py           keyframe discovery and key-horizon segmentation ("Keyframe Discovery")
    key_horizon_batch.py   batches of key-horizons (or fixed clips) from demos for pretraining
    conv_stem.py           the early convolution stem and pixel patches (mask conv features, not pixels)
    masking.py             which conv-feature tokens the encoder sees ("View&Tube Masking")
    vit.py                 pre-norm ViT blocks and the fixed 2-D sin-cos position table
    kmv_mae.py             KMV-MAE: the key-horizon multi-view masked autoencoder (Eq. 1, L^kmvmae)
    pretrain.py            KMV-MAE pretraining on stored demos, and loading the frozen encoder
    pretrain_data.py       the demos a pretraining run trains and is evaluated on, split per task
    report.py              held-out evaluation of a pretraining run: eval.json and PNG grids
    online_mae.py          the KMV-MAE kept training during RL, one MAE update per agent update
    tcn.py                 a time-contrastive encoder for the TCN+WM baseline
    pretrained_encoder.py  a frozen pre-trained image encoder from a local file (CLIP+WM, MAE+WM baselines)
    representation.py      which representation a run's world model sees, made and loaded by one pair of calls
    front_encoder.py       the frozen front-camera encoder as a NumPy callable (what the replay and actors call)

Imports run one way: conv_stem, masking, vit <- kmv_mae <- pretrain <- pretrain_data <- representation <-
front_encoder; keyframes <- key_horizon_batch <- pretrain, online_mae.
"""
