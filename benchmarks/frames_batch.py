"""A frames batch (agent.mae_online) on the wire: whether the augmented front view should travel as an image (as
it does) or as its shift/jitter parameters, rebuilt by the learner from the stored front view.

Builds one request's worth of a frames batch at a replay preset's size (random four-view frames, the preset's
shift/jitter drawn per row as the replay does: a row augmented with probability augmented_copies / (1 + copies)),
fills a ``SampleBatch`` response (ros/sample_batch.py) and reads it back, --repeats times, and times rebuilding the
front views from the parameters (data/augment.py apply_shift_jitter, the work that would move to the learner's
thread). Side by side in one run: the bytes sent against the bytes with parameters (2 int8 + 2 float64 a step)
instead of the image, the time those bytes take at --mb-per-s, and the rebuild.

Run:  python benchmarks/frames_batch.py [--preset paper] [--batch 8] [--seq-len 50] [--repeats 5] [--mb-per-s 190]
Last line: JSON {bytes_sent, bytes_with_parameters, saved_transfer_ms, rebuild_ms_p50, read_back_ms_p50, ...}.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="paper", help="config/replay.yaml preset (default paper: 96 px)")
    ap.add_argument("--batch", type=int, default=8,
                    help="sequences in the request (default 8: one of the paper preset's six parts of 48)")
    ap.add_argument("--seq-len", type=int, default=50, help="steps per sequence (default 50, MV-MWM's)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mb-per-s", type=float, default=190.0,
                    help="loopback DDS throughput for the transfer estimate (default 190, FINDINGS.md's measure)")
    args = ap.parse_args()
    if args.batch < 1 or args.seq_len < 1 or args.repeats < 1:
        ap.error("--batch, --seq-len and --repeats must be >= 1")

    from robohorizon_msgs.srv import SampleBatch
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.data.augment import apply_shift_jitter, draw_shift_jitter
    from robohorizon_nodes.data.replay_config import sample_batch_bytes
    from robohorizon_nodes.ros.sample_batch import batch_to_response, response_to_batch

    cfg = load_section("replay", preset=args.preset)
    b, t, r, views = args.batch, args.seq_len, cfg.resolution, len(cfg.stored_views)
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (b, t, views, r, r, 3), dtype=np.uint8)
    shift, contrast, brightness = np.zeros((b, t, 2), np.int64), np.ones((b, t)), np.zeros((b, t))
    augmented_rows = rng.random(b) < cfg.augmented_copies / (1 + cfg.augmented_copies)
    for row in np.flatnonzero(augmented_rows):
        drawn = draw_shift_jitter(1, t, cfg.shift_pad_px, cfg.brightness_delta, cfg.contrast_range, rng)
        shift[row], contrast[row], brightness[row] = drawn.shift[0], drawn.contrast[0], drawn.brightness[0]

    def rebuild(views):     # (B, T, V, H, W, 3) -> the (B, T, H, W, 3) augmented front views
        return np.stack([apply_shift_jitter(views[row, :, 0], shift[row], contrast[row], brightness[row])
                         for row in range(b)])

    batch = {"frames": frames, "front": rebuild(frames), "action": rng.uniform(-1, 1, (b, t, 4)).astype(np.float32), "reward": np.zeros((b, t), np.float32),
             "is_first": np.zeros((b, t), bool), "is_demo": np.zeros((b, t), bool), "success": np.zeros((b, t), bool),
             "horizon_id": np.zeros((b, t), np.int32), "steps_to_horizon_end": np.ones((b, t), np.int32)}

    fill_s, back_s, rebuild_s = [], [], []
    for k in range(args.repeats):
        t0 = time.perf_counter()
        response = batch_to_response(batch, SampleBatch.Response(), replay_steps=b * t)
        t1 = time.perf_counter()
        back, _ = response_to_batch(response)
        t2 = time.perf_counter()
        rebuilt = rebuild(back["frames"])
        t3 = time.perf_counter()
        fill_s.append(t1 - t0)
        back_s.append(t2 - t1)
        rebuild_s.append(t3 - t2)
        if not (np.array_equal(back["front"], batch["front"]) and np.array_equal(rebuilt, batch["front"])):
            print("frames_batch: the front view read back or rebuilt differs from the replay's", file=sys.stderr)
            return 1
        print(f"[{k + 1}/{args.repeats}] fill {1e3 * fill_s[-1]:.0f} ms, read back {1e3 * back_s[-1]:.0f} ms, "
              f"rebuild from parameters {1e3 * rebuild_s[-1]:.0f} ms", flush=True)

    sent = sample_batch_bytes(cfg, b, t, None, serve_frames=True)
    with_parameters = sent - b * t * r * r * 3 + b * t * (2 + 2 * 8)
    saved_ms = round(1e3 * (sent - with_parameters) / (args.mb_per_s * 1e6), 1)
    ms = lambda xs: round(1e3 * float(np.median(xs)), 1)  # noqa: E731
    out = {"preset": args.preset, "batch": b, "seq_len": t, "resolution": r, "views": views,
           "augmented_rows": int(augmented_rows.sum()), "bytes_sent": sent, "bytes_with_parameters": with_parameters,
           "bytes_ratio": round(with_parameters / sent, 3), "saved_transfer_ms": saved_ms,
           "fill_ms_p50": ms(fill_s), "read_back_ms_p50": ms(back_s), "rebuild_ms_p50": ms(rebuild_s),
           "rebuild_over_saved_transfer": round(ms(rebuild_s) / saved_ms, 2)}
    print(f"{b} x {t} steps at {r} px, {views} views + the front image: {sent / 2**20:.1f} MiB; with parameters "
          f"instead {with_parameters / 2**20:.1f} MiB (ratio {out['bytes_ratio']}), saving ~{saved_ms} ms of "
          f"transfer at {args.mb_per_s:.0f} MB/s; rebuilding {out['augmented_rows']} augmented rows would cost the "
          f"learner {out['rebuild_ms_p50']} ms ({out['rebuild_over_saved_transfer']}x the transfer saved; the "
          f"read-back as sent: {out['read_back_ms_p50']} ms)")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
