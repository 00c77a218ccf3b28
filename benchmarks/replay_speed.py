"""Replay speed and size for a config/replay.yaml preset: insert time per step, bytes per step, sample() time.

Fills a fresh replay (in a temporary folder unless --root) with random 200-step episodes (20% demos) encoded by a
randomly initialised KMV-MAE of the sense preset (``encode_front``, the real cost at insert time) for the first
--real-episodes and a zero encoder of the same output shape after that (so filling to --steps stays quick), then
times sample() for batch x seq_len (clean and augmented copies) and a reopen (sha256 verification of every file).
Run:  python benchmarks/replay_speed.py [--preset cpu] [--steps 20000] [--batch 16] [--seq-len 50] [--threads 1]
Last line: JSON {insert_s_per_step_real_encoder, disk_bytes_per_step, ram_bytes_per_step, sample_p50_ms, ...}.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np


def random_episode(seed: int, length: int, resolution: int):
    from robohorizon_nodes.data.episode import Episode

    r = np.random.default_rng(seed)
    return Episode(task="bench", seed=seed, images=r.integers(0, 256, (length, 4, resolution, resolution, 3), np.uint8),
                   joint_pos=np.zeros((length, 9), np.float32), joint_vel=r.standard_normal((length, 9), np.float32),
                   gripper_open=(np.arange(length) % 80 < 40).astype(np.float32),
                   gripper_opening_m=np.zeros(length, np.float32), action=np.zeros((length, 4), np.float32),
                   state=np.zeros((length, 1), np.float32), reward=np.zeros(length, np.float32),
                   stage=np.zeros(length, np.int16), success=np.zeros(length, bool), state_names=("x",))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="cpu", help="config/replay.yaml and config/sense.yaml preset (default cpu)")
    p.add_argument("--steps", type=int, default=20_000, help="steps to fill the replay with (default 20000)")
    p.add_argument("--real-episodes", type=int, default=3, help="episodes encoded by the real (random) KMV-MAE")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--seq-len", type=int, default=50)
    p.add_argument("--threads", type=int, default=1, help="torch threads for the encoder (default 1)")
    p.add_argument("--root", default=None, help="replay folder (default: a fresh temporary folder)")
    args = p.parse_args()

    import torch

    import robohorizon_nodes.data.replay_config  # noqa: F401
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.data.replay import Replay
    from robohorizon_nodes.sense.kmv_mae import KMVMAE
    from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter

    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    sense_cfg, cfg = load_section("sense", preset=args.preset), load_section("replay", preset=args.preset)
    model = KMVMAE(sense_cfg).eval()
    shape = model.encode_front(torch.zeros(1, cfg.resolution, cfg.resolution, 3, dtype=torch.uint8)).shape[1:]
    encoder = {"real": lambda x: model.encode_front(torch.from_numpy(x)).numpy()}
    encoder["zero"] = lambda x: np.zeros((len(x), *shape), np.float32)
    use = {"name": "real"}
    root = args.root or tempfile.mkdtemp(prefix="replay_speed_")
    replay = Replay(root, cfg, lambda x: encoder[use["name"]](x), KeyHorizonSegmenter.from_config(sense_cfg), 0.02)
    length, real_s, i = 200, [], 0
    while replay.num_steps() < args.steps:
        use["name"] = "real" if i < args.real_episodes else "zero"
        t = time.perf_counter()
        replay.insert(random_episode(i, length, cfg.resolution), demo=i % 5 == 0, key=("bench", i))
        if use["name"] == "real":
            real_s.append((time.perf_counter() - t) / length)
        i += 1
        if i % 20 == 0:
            print(f"filled {replay.num_steps()} / {args.steps} steps", flush=True)
    chunk_dir = os.path.join(root, "chunks")
    disk = sum(os.path.getsize(os.path.join(chunk_dir, f)) for f in os.listdir(chunk_dir)) / replay.num_steps()
    timings = {}
    for clean in (False, True):
        ts = []
        for _ in range(30):
            t = time.perf_counter()
            replay.sample(batch_size=args.batch, seq_len=args.seq_len, clean=clean)
            ts.append(time.perf_counter() - t)
        timings["clean" if clean else "augmented"] = (1e3 * np.median(ts), 1e3 * np.percentile(ts, 99))
    t = time.perf_counter()
    Replay(root, cfg, None, KeyHorizonSegmenter.from_config(sense_cfg), 0.02)
    reopen_s = time.perf_counter() - t
    loaded = next(iter(replay._loaded.values()))
    ram = sum(v.nbytes for k, v in loaded.items() if isinstance(v, np.ndarray) and k != "feat") / loaded["length"]
    result = {"preset": args.preset, "steps": replay.num_steps(), "episodes": len(replay),
              "insert_s_per_step_real_encoder": float(np.median(real_s)), "disk_bytes_per_step": round(disk),
              "feat_bytes_per_step_memory_mapped": loaded["feat"][:, 0].nbytes,
              "ram_bytes_per_step": round(ram), "sample_p50_ms": round(timings["augmented"][0], 2),
              "sample_p99_ms": round(timings["augmented"][1], 2), "sample_clean_p50_ms": round(timings["clean"][0], 2),
              "reopen_s": round(reopen_s, 2), "batch": [args.batch, args.seq_len], "threads": args.threads,
              "load_avg_1min": os.getloadavg()[0]}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
