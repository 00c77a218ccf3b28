"""Sense (paper §3.3): keyframe discovery, key-horizons and the KMV-MAE multi-view representation."""
