"""Typed config of the replay (``config/replay.yaml``): capacity, sequence length, demo ratio, augmentation."""

from __future__ import annotations

import dataclasses

from robohorizon_nodes.config import ConfigError, register_section
from robohorizon_nodes.data.action_space import ACTION_DIM
from robohorizon_nodes.data.episode import PROPRIO_DIM, VIEW_NAMES


@register_section("replay")
@dataclasses.dataclass
class ReplayConfig:
    # --- size ---
    capacity_steps: int = 2_000_000  # MV-MWM (MVMWM_DEFAULTS.md: replay capacity 2e6 steps); demos never evicted
    # --- sampling ---
    seq_len: int = 50  # MV-MWM: batch of sequences x 50 steps
    batch_size: int = 48  # MV-MWM: 48 sequences = 36 online + 12 demo
    demo_fraction: float = 0.25  # MV-MWM: 12 of 48 sequences from the demo replay (1:3 demo:online)
    demos_in_online_pool: bool = True  # MV-MWM inserts the demos into the online replay too
    # Our choice, against MV-MWM's prioritize_ends (start = min(uniform, len - seq_len), DreamerV2): on ~85-step
    # demos with 50-step sequences that clamp put 60% of starts at len - 50 and sampled step 0 at 1% of the mean
    # rate, steps 0..12 (the reach to the object) at <= 25%; the BC baseline then erred most there (xyz MSE 0.31 at
    # step 0 vs ~0.01 mid-episode). Alone it did not lift BC off 0% (2,500 updates, 20 seeds); it is a bias, not
    # the whole cause. Sequences here continue into the next episode, so a uniform start covers every step.
    prioritize_ends: bool = False
    # --- stored data ---
    resolution: int = 64  # sense cpu preset (64 px); an episode at another resolution is refused
    stored_views: tuple[str, ...] = VIEW_NAMES  # uint8 frames kept on disk; the front view is always kept
    # --- augmentation of the front view, features cached per copy (FINDINGS.md: crop copies 5-25% -> 40-65% BC) ---
    augmented_copies: int = 4  # our choice: the FINDINGS.md probe's 4 crop copies (+ the clean frame = 5)
    shift_pad_px: int = 4  # DrQ: replicate-pad 4 px, random crop back to the resolution
    brightness_delta: float = 0.1  # our choice: +-10% of full scale (MV-MWM jitters brightness; its value not read)
    contrast_range: float = 0.1  # our choice: contrast factor in [0.9, 1.1] (MV-MWM jitters contrast)
    augment_seed: int = 0  # copies are a function of (augment_seed, episode key): reproducible across restarts
    encode_batch: int = 256  # images per encoder call at insert time (our choice: bounds peak RAM)
    # --- durability ---
    verify_on_open: bool = True  # recompute every file's sha256 on open (our choice: a corrupt chunk fails loudly)
    # --- chunked inserts over the service (replay_node) ---
    max_message_bytes: int = 64 * 2**20  # our choice: a chunk in (~1,300 four-view 64 px steps) or a batch out
    #                       larger than 64 MB is refused; 32 MB over DDS took ~180 ms (FINDINGS.md), more stalls the node
    # Sequences one ~/sample request may ask for (the limiter counts sequences: one request of 40,000 would spend
    # the whole error buffer at once). Our choice: 256, 5x MV-MWM's 48; every learner preset asks for fewer.
    max_sample_sequences: int = 256
    # Actor ids whose ~/insert chunks may go into the demo pool (demo=true); empty = none: only the replay's own
    # demo_store loader fills it. A configuration decision, not authentication: ROS 2 without SROS2 cannot tell
    # who sent a request, so this stops a misconfigured or buggy client, not a hostile one.
    demo_insert_actor_ids: tuple[str, ...] = ()
    # Staged chunks of an episode that can never complete (data/replay_chunks.py, "Stale staged chunks"): dropped
    # at once when the same actor's newer episode is committed, and once this many chunks of other episodes were
    # staged since its last chunk (0 = never by count). A count, not seconds: it stands still while the replay is
    # down or every actor is held back by the rate limiter, when a live actor cannot send either. Our choice: 10,000
    # (~1e6 env steps of 100-step chunks); a live actor's next chunk follows within a few of the others' (its spool
    # sends in order; ~200 at 8 actors through a 60 s backoff), so only an actor that never returns loses its one
    # unfinished episode, at most one per actor id.
    stale_staged_after_chunks: int = 10_000
    # --- samples-per-insert rate limiter (data/rate_limiter.py, Reverb's SampleToInsertRatio) ---
    # inserts count env steps committed to the replay, samples count sequences served
    samples_per_insert: float = 3.0  # MV-MWM: one update of 48 sequences every 16 env steps = 3 sequences per step
    min_size_to_sample: int = 50  # our choice: one sequence length of steps (MV-MWM has no random prefill)
    error_buffer: float = 48_000.0  # our choice: 1,000 updates x 48 sequences of slack, the size of MV-MWM's
    #                                 demo-only agent pretraining (1,000 updates) before the first online step
    rate_limit_inserts: bool = False  # True: refuse actors' inserts beyond the band above; a refused actor keeps the
    #                    chunk in its spool, retries, and starts no new episode until the replay accepts again
    #                    (Reverb's blocking insert, as back-pressure: ros/chunk_sender.py, nodes/actor_node.py)
    insert_error_buffer: float = 0.0  # the insert side of the band alone (Reverb's (min, max) error_buffer pair);
    #                    0 = error_buffer (symmetric, Reverb's default)

    def validate(self) -> None:
        if self.capacity_steps < 1:
            raise ValueError(f"capacity_steps must be >= 1, got {self.capacity_steps}")
        if self.seq_len < 1 or self.batch_size < 1:
            raise ValueError(f"seq_len and batch_size must be >= 1, got {self.seq_len}, {self.batch_size}")
        if not 0.0 <= self.demo_fraction <= 1.0:
            raise ValueError(f"demo_fraction must be in [0, 1], got {self.demo_fraction}")
        if self.resolution < 8:
            raise ValueError(f"resolution must be >= 8, got {self.resolution}")
        unknown = set(self.stored_views) - set(VIEW_NAMES)
        if unknown or "front" not in self.stored_views:
            raise ValueError(f"stored_views must include 'front' and name only {VIEW_NAMES}, got {self.stored_views}")
        if self.augmented_copies < 0 or self.shift_pad_px < 0 or self.encode_batch < 1:
            raise ValueError("augmented_copies and shift_pad_px must be >= 0, encode_batch >= 1")
        if self.stale_staged_after_chunks < 0:
            raise ValueError(f"stale_staged_after_chunks must be >= 0 (0 = never by count), got "
                             f"{self.stale_staged_after_chunks}")
        if self.max_message_bytes < 1:
            raise ValueError(f"max_message_bytes must be >= 1, got {self.max_message_bytes}")
        if not 1 <= self.batch_size <= self.max_sample_sequences:
            raise ValueError(f"max_sample_sequences must be >= batch_size {self.batch_size}, got "
                             f"{self.max_sample_sequences}")
        if not self.samples_per_insert > 0 or self.min_size_to_sample < 1:
            raise ValueError(f"samples_per_insert must be > 0 and min_size_to_sample >= 1, got "
                             f"{self.samples_per_insert}, {self.min_size_to_sample}")
        if self.error_buffer < max(1.0, self.samples_per_insert):
            raise ValueError(f"error_buffer must be >= max(1, samples_per_insert) (Reverb: a smaller one can "
                             f"deadlock), got {self.error_buffer}")
        if self.insert_error_buffer and self.insert_error_buffer < max(1.0, self.samples_per_insert):
            raise ValueError(f"insert_error_buffer must be 0 (= error_buffer) or >= max(1, samples_per_insert), "
                             f"got {self.insert_error_buffer}")
        if self.brightness_delta < 0 or not 0 <= self.contrast_range < 1:
            raise ValueError("brightness_delta must be >= 0 and contrast_range in [0, 1)")


def sample_parts(cfg: ReplayConfig, batch_size: int, seq_len: int, feat_shape: tuple[int, int] | None,
                 serve_frames: bool = False, serve_proprio: bool = False) -> int:
    """In how many requests a learner must ask for one batch of ``batch_size`` sequences so that no reply is over
    ``max_message_bytes``: the smallest divisor k of batch_size whose batch_size / k sequences fit (a divisor, so the
    parts are equal and the replay's per-request demo share, round(n * demo_fraction), adds up as for one request
    whenever n * demo_fraction is whole). ValueError when not even one sequence fits."""
    one = sample_batch_bytes(cfg, 1, seq_len, feat_shape, serve_frames, serve_proprio)
    if one > cfg.max_message_bytes:
        raise ValueError(f"one sequence of {seq_len} steps is {one / 2**20:.1f} MB, over replay.max_message_bytes "
                         f"{cfg.max_message_bytes / 2**20:.0f} MB: give a shorter agent.seq_len (or a larger "
                         f"replay.max_message_bytes)")
    # parts = batch_size (one sequence each) always fits here, so the search ends
    return next(parts for parts in range(1, int(batch_size) + 1)
                if batch_size % parts == 0 and one * (batch_size // parts) <= cfg.max_message_bytes)


def check_frames_replay(cfg: ReplayConfig, mae, where: str = "") -> None:
    """ConfigError unless the replay stores every view the online MAE trains on, in order (agent.mae_online: its
    multi-view batch comes from the replay's frames). The one-process trainer's replay and replay_node both ask."""
    views_needed = VIEW_NAMES if mae.views == len(VIEW_NAMES) else VIEW_NAMES[:1]
    if tuple(cfg.stored_views[:len(views_needed)]) != views_needed:
        place = f" {where}" if where else ""
        raise ConfigError(f"replay.stored_views {list(cfg.stored_views)}{place}: agent.mae_online trains the KMV-MAE "
                          f"on the replay's frames and needs {list(views_needed)}")


def sample_batch_bytes(cfg: ReplayConfig, batch_size: int, seq_len: int, feat_shape: tuple[int, int] | None,
                       serve_frames: bool = False, serve_proprio: bool = False) -> int:
    """Bytes of a batch as replay_node sends it (ros/sample_batch.py): per step float16 features (none before the
    replay knows their shape) or, serving frames, every stored view and the front view as uint8; the
    proprioception when served; four float32 actions, a float32 reward, three bools and two int32 labels."""
    if serve_frames:
        observation = (len(cfg.stored_views) + 1) * cfg.resolution * cfg.resolution * 3
    else:
        n_tokens, dim = feat_shape or (0, 0)
        observation = n_tokens * dim * 2
    proprio = PROPRIO_DIM * 4 if serve_proprio else 0
    return int(batch_size) * int(seq_len) * (observation + proprio + ACTION_DIM * 4 + 4 + 3 + 2 * 4)
