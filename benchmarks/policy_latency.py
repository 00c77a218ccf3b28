"""One control step on 1 thread: front image (64 px uint8) -> KMV-MAE ``encode_front`` (cpu preset of
config/sense.yaml, randomly initialised: timing only) -> ``Policy.act`` (cpu preset of config/agent.yaml, the
weights a fresh Learner exports). Reports p50 / p99 of the whole step and of each half.
Run:  python benchmarks/policy_latency.py [--steps 500] [--explore] [--agent-preset cpu]
Last line: JSON {p50_ms, p99_ms, encode_p50_ms, act_p50_ms, steps, load_avg}.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

from robohorizon_nodes.act.learner import Learner
from robohorizon_nodes.act.policy import Policy
from robohorizon_nodes.config import load_section
from robohorizon_nodes.sense import config as _sense_config  # noqa: F401  (registers the "sense" section)
from robohorizon_nodes.sense.kmv_mae import KMVMAE


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=500, help="timed control steps (after 20 warm-up steps)")
    ap.add_argument("--explore", action="store_true", help="sample actions (default: eval mode, the actor's mode)")
    ap.add_argument("--agent-preset", default="cpu")
    ap.add_argument("--sense-preset", default="cpu")
    args = ap.parse_args()
    torch.set_num_threads(1)
    sense = load_section("sense", preset=args.sense_preset)
    mae = KMVMAE(sense).eval()
    cfg = load_section("agent", preset=args.agent_preset)
    probe = mae.encode_front(torch.zeros(1, sense.resolution, sense.resolution, 3, dtype=torch.uint8))
    feat_shape = tuple(probe.shape[1:])
    policy = Policy(cfg, feat_shape, max_delta_m=0.02)
    policy.load_weights(Learner(cfg, feat_shape, seed=0).export_policy())
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, size=(32, sense.resolution, sense.resolution, 3), dtype=np.uint8)
    total, encode, act = [], [], []
    for i in range(20 + args.steps):
        t0 = time.perf_counter()
        feat = mae.encode_front(torch.from_numpy(frames[i % len(frames)][None]))[0].numpy()
        t1 = time.perf_counter()
        policy.act(feat, explore=args.explore)
        t2 = time.perf_counter()
        if i >= 20:
            total.append(t2 - t0)
            encode.append(t1 - t0)
            act.append(t2 - t1)
    ms = lambda xs, q: round(float(np.percentile(xs, q)) * 1e3, 3)  # noqa: E731
    print(f"control step ({args.steps} steps, 1 thread, {sense.resolution} px, feat {feat_shape}): "
          f"p50 {ms(total, 50)} ms  p99 {ms(total, 99)} ms  (encode_front p50 {ms(encode, 50)} ms, "
          f"Policy.act p50 {ms(act, 50)} ms)")
    print(json.dumps({"p50_ms": ms(total, 50), "p99_ms": ms(total, 99), "encode_p50_ms": ms(encode, 50),
                      "encode_p99_ms": ms(encode, 99), "act_p50_ms": ms(act, 50), "act_p99_ms": ms(act, 99),
                      "steps": args.steps, "explore": args.explore, "load_avg": os.getloadavg()}))


if __name__ == "__main__":
    main()
