"""replay_node over its services, across processes: insert and sample round-trip times.

Starts ``launch_scripts/replay_node.sh`` (a fresh root in a temporary folder, ``mae_run:=random:0`` unless --mae-run,
the --preset replay config) and, from this process, inserts --episodes random four-view episodes of --length steps in
chunks of --chunk steps, then draws --samples batches of the preset's batch x seq_len. Reports p50/p90 of: a chunk
that is only staged (decode + checks + fsync), the last chunk of an episode (plus assembly, encoding of 1 + copies
front frames per step by the MAE, and the manifest replace), and a sample (features as float16 bytes).
Run:  python benchmarks/replay_service.py [--preset cpu] [--episodes 4] [--length 200] [--chunk 50] [--samples 50]
Last line: JSON {stage_chunk_p50_ms, commit_chunk_p50_ms, sample_p50_ms, sample_mb, ...}.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def percentiles(values_s: list[float]) -> tuple[float, float]:
    return (round(float(np.percentile(values_s, 50)) * 1e3, 2), round(float(np.percentile(values_s, 90)) * 1e3, 2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="cpu", help="config/replay.yaml preset (default cpu)")
    ap.add_argument("--mae-run", default="random:0", help="KMV-MAE run dir for the features (default random:0)")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--length", type=int, default=200, help="steps per episode (default 200)")
    ap.add_argument("--chunk", type=int, default=50, help="steps per chunk (default 50)")
    ap.add_argument("--samples", type=int, default=50, help="sample requests to time (default 50)")
    args = ap.parse_args()

    import rclpy
    from rclpy.node import Node

    from benchmarks.replay_speed import random_episode
    from robohorizon_msgs.srv import InsertChunk, SampleBatch
    from robohorizon_nodes.ros.convert import episode_to_chunk
    from tests.ros_harness import RosHarness
    from tests.test_data_replay_chunks import piece

    domain = int(os.environ.get("ROS_DOMAIN_ID", "42"))
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain))
        log = open(Path(tmp) / "replay_node.log", "wb")
        proc = subprocess.Popen(["bash", str(ROOT / "launch_scripts/replay_node.sh"), "--ros-args", "-p",
                                 f"root:={tmp}/replay", "-p", f"mae_run:={args.mae_run}", "-p", f"preset:={args.preset}",
                                 "-p", "min_size_to_sample:=1", "-p", "stats_period_s:=0.0"],
                                env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        harness = RosHarness(domain_id=domain)
        try:
            peer = harness.add(Node("replay_service_bench", context=harness.context))
            insert = peer.create_client(InsertChunk, "/robohorizon/replay_node/insert")
            sample = peer.create_client(SampleBatch, "/robohorizon/replay_node/sample")
            harness.spin_until(insert.service_is_ready, 180.0, "replay_node")
            harness.spin_for(1.0)  # let both directions of the service match
            stage_s, commit_s, sample_s = [], [], []
            chunk_mb = 0.0
            for e in range(args.episodes):
                ep = dataclasses.replace(random_episode(e, args.length, 64), task="phone_on_base")
                bounds = list(range(0, args.length, args.chunk)) + [args.length]
                for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
                    last = b == args.length
                    msg = episode_to_chunk(piece(ep, a, b), actor_id="bench", episode_id=e, chunk_index=i,
                                           last_chunk=last)
                    chunk_mb = len(msg.images) / 1e6
                    t0 = time.perf_counter()
                    res = harness.call(insert, InsertChunk.Request(chunk=msg), timeout_s=120.0)
                    (commit_s if last else stage_s).append(time.perf_counter() - t0)
                    if not res.ok:
                        raise SystemExit(f"insert refused: {res.message}")
                print(f"episode {e + 1}/{args.episodes}: {res.episodes} episodes, {res.steps} steps", flush=True)
            mb = 0.0
            for _ in range(args.samples):
                t0 = time.perf_counter()
                res = harness.call(sample, SampleBatch.Request(), timeout_s=60.0)
                sample_s.append(time.perf_counter() - t0)
                if not res.ok:
                    raise SystemExit(f"sample refused: {res.message}")
                mb = len(res.features) / 1e6
        finally:
            harness.close()
            proc.terminate()
            proc.wait(timeout=20)
            log.close()
    out = {"stage_chunk_p50_ms": percentiles(stage_s)[0], "stage_chunk_p90_ms": percentiles(stage_s)[1],
           "commit_chunk_p50_ms": percentiles(commit_s)[0], "commit_chunk_p90_ms": percentiles(commit_s)[1],
           "sample_p50_ms": percentiles(sample_s)[0], "sample_p90_ms": percentiles(sample_s)[1],
           "chunk_steps": args.chunk, "chunk_image_mb": round(chunk_mb, 2), "episode_steps": args.length,
           "batch": f"{res.batch_size}x{res.sequence_length}", "sample_mb": round(mb, 2), "preset": args.preset}
    print(f"{'what':<34}{'p50 ms':>10}{'p90 ms':>10}")
    for name, values in (("insert, staged only", stage_s), ("insert, last chunk (commit)", commit_s),
                         ("sample", sample_s)):
        print(f"{name:<34}{percentiles(values)[0]:>10}{percentiles(values)[1]:>10}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
