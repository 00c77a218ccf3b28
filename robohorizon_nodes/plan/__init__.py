"""Plan (paper §3.4): the RSSM world model on frozen KMV-MAE features."""
