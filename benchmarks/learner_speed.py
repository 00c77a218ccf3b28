"""Learner updates/s and peak RSS on cached features: RSSM deter 256 / 512 / 1024 (hidden = deter, the
rest of the `cpu` preset), batch 16 x 50 of 16 tokens x 128 (the cpu KMV-MAE's encode_front), horizon cap 15,
1 and 2 threads, fp32 and bf16. One update = world-model step + imagination + actor step + critic step.

Each cell runs in its own child process so its peak RSS is its own. Synthetic batch: random features, key-horizons
of 30 steps (so every update imagines the full 15), a quarter of the sequences demos.
Run:  python benchmarks/learner_speed.py                    # the whole grid (12 cells)
      python benchmarks/learner_speed.py --deter 256        # one deter, every threads x precision
      python benchmarks/learner_speed.py --deter 256 --threads 2 --precision fp32   # one cell, prints its JSON
      python benchmarks/learner_speed.py --deter 256 --threads 1 --precision fp32 --compile   # agent.compile
      python benchmarks/learner_speed.py --deter 256 --threads 1 --precision fp32 --mae-online   # agent.mae_online
Last line: JSON {grid: [...], deter256_updates_per_s, deter256_peak_rss_mb} (best 2-thread deter-256 cell).
--compile: the warm-up update includes compilation (its time is the cell's ``first_update_s``). --mae-online: the
batch is uint8 frames (front + 4 views at the cpu KMV-MAE's 64 px) instead of features, and every update first
steps a randomly initialised cpu-preset KMV-MAE on ``mae_batch_size`` key-horizon clips of it, then encodes the
16 x 50 front frames with it (timing only: the images are noise).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time


def synthetic_batch(batch: int, steps: int, tokens: int, dim: int, seed: int = 0) -> dict:
    import numpy as np

    rng = np.random.default_rng(seed)
    action = rng.uniform(-1, 1, size=(batch, steps, 4)).astype(np.float32)
    is_first = np.zeros((batch, steps), bool)
    is_first[:, 0] = True
    action[is_first] = 0.0
    return {"feat": rng.normal(size=(batch, steps, tokens, dim)).astype(np.float32), "action": action,
            "reward": rng.uniform(0, 4, size=(batch, steps)).astype(np.float32), "is_first": is_first,
            "is_demo": np.arange(batch)[:, None].repeat(steps, 1) < batch // 4,
            "steps_to_horizon_end": (30 - np.arange(steps) % 30)[None].repeat(batch, 0).astype(np.int32)}


def frames_batch(data: dict, resolution: int, seed: int = 0) -> dict:
    """``synthetic_batch`` with uint8 front / 4-view frames and horizon ids (key-horizons of 30 steps), no feat."""
    import numpy as np

    rng = np.random.default_rng(seed)
    b, t = data["reward"].shape
    frames = rng.integers(0, 256, size=(b, t, 4, resolution, resolution, 3), dtype=np.uint8)
    out = {k: v for k, v in data.items() if k != "feat"}
    return out | {"frames": frames, "front": frames[:, :, 0].copy(),
                  "horizon_id": (np.arange(t) // 30)[None].repeat(b, 0).astype(np.int32)}


def measure(deter: int, threads: int, precision: str, updates: int, batch: int, steps: int, encoder: str,
            stride: int | None, compile_: bool = False, mae_online: bool = False, device: str = "cpu") -> dict:
    import torch

    from robohorizon_nodes.act.learner import Learner
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.torch_device import resolve_device

    dev = resolve_device(device)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)   # CUDA runs ahead of the host

    torch.set_num_threads(threads)
    cfg = load_section("agent", preset="cpu", overrides={"deter": deter, "hidden": deter, "precision": precision,
                                                         "batch_size": batch, "seq_len": steps, "horizon_cap": 15,
                                                         "encoder": encoder, "compile": compile_,
                                                         "mae_online": mae_online,
                                                         **({} if stride is None else {"imag_start_stride": stride})})
    mae = None
    data = synthetic_batch(batch, steps, 16, 128)
    if mae_online:
        from robohorizon_nodes.sense.kmv_mae import KMVMAE

        torch.manual_seed(0)
        mae = KMVMAE(load_section("sense", preset="cpu"))     # 16 tokens x 128, 64 px: the cached cells' features
        data = frames_batch(data, mae.cfg.resolution)
    learner = Learner(cfg, (16, 128), seed=0, mae=mae, device=device)
    t_first = time.perf_counter()
    learner.update(data)  # warm-up: allocator, kernels (and the compilation with --compile)
    sync()
    first_update_s = time.perf_counter() - t_first
    t0 = time.perf_counter()
    for _ in range(updates):
        metrics = learner.update(data)
    sync()
    dt = time.perf_counter() - t0
    return {"device": str(learner.device),
            "peak_gpu_mb": round(torch.cuda.max_memory_allocated(dev) / 2**20, 1) if dev.type == "cuda" else 0.0,
            "deter": deter, "threads": threads, "precision": precision, "encoder": encoder, "batch": batch,
            "imag_start_stride": cfg.imag_start_stride, "compile": compile_, "mae_online": mae_online,
            "mae_batch_size": cfg.mae_batch_size if mae_online else 0, "first_update_s": round(first_update_s, 2),
            "seq_len": steps, "updates_per_s": round(updates / dt, 3), "s_per_update": round(dt / updates, 3),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
            "wm_loss": round(metrics["wm_loss"], 3), "skipped": metrics["skipped_updates"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--deter", type=int, nargs="*", default=[256, 512, 1024], help="RSSM deter sizes (hidden = deter)")
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--precision", nargs="*", default=["fp32", "bf16"], choices=["fp32", "bf16"])
    ap.add_argument("--encoder", default="flatten", choices=["flatten", "attention"])
    ap.add_argument("--updates", type=int, default=5, help="timed updates per cell (after one warm-up)")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--seq-len", type=int, default=50)
    ap.add_argument("--stride", type=int, default=None, help="imag_start_stride (default: the cpu preset's)")
    ap.add_argument("--compile", action="store_true", help="agent.compile: torch.compile the learner's losses")
    ap.add_argument("--mae-online", action="store_true",
                    help="agent.mae_online: frames batch, one KMV-MAE step + re-encoding per update")
    ap.add_argument("--device", nargs="*", default=["auto"],
                    help="learner devices to measure side by side: auto (CUDA when present), cpu, cuda, cuda:<i>")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(measure(args.deter[0], args.threads[0], args.precision[0], args.updates, args.batch,
                                 args.seq_len, args.encoder, args.stride, args.compile, args.mae_online,
                                 args.device[0])))
        return
    grid = []
    cells = [(device, deter, threads, precision) for device in args.device for deter in args.deter
             for threads in args.threads for precision in args.precision]
    for device, deter, threads, precision in cells:
        cmd = [sys.executable, __file__, "--child", "--device", device, "--deter", str(deter),
               "--threads", str(threads), "--precision", precision, "--encoder", args.encoder,
               "--updates", str(args.updates),
               "--batch", str(args.batch), "--seq-len", str(args.seq_len)]
        cmd += [] if args.stride is None else ["--stride", str(args.stride)]
        cmd += (["--compile"] if args.compile else []) + (["--mae-online"] if args.mae_online else [])
        out = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
        if out.returncode:
            raise SystemExit(f"cell {device} deter {deter} threads {threads} {precision} failed:\n{out.stderr}")
        cell = json.loads(out.stdout.strip().splitlines()[-1])
        grid.append(cell)
        print(f"{cell['device']:6s}  deter {deter:5d}  threads {threads}  {precision}  "
              f"{cell['updates_per_s']:6.3f} updates/s  "
              f"peak RSS {cell['peak_rss_mb']:7.1f} MB  (batch {args.batch} x {args.seq_len}, {args.encoder}, "
              f"stride {cell['imag_start_stride']}{', compiled' if args.compile else ''}"
              f"{', MAE online' if args.mae_online else ''}; first update {cell['first_update_s']} s)",
              flush=True)
    best = [c for c in grid if c["deter"] == 256 and c["threads"] == 2] or [c for c in grid if c["deter"] == 256]
    top = max(best, key=lambda c: c["updates_per_s"]) if best else None
    per_device = {}
    for c in grid:
        per_device[c["device"]] = max(per_device.get(c["device"], 0.0), c["updates_per_s"])
    print(json.dumps({"grid": grid, "load_avg": os.getloadavg(), "devices": sorted(per_device),
                      "best_updates_per_s_by_device": per_device,
                      "deter256_updates_per_s": top and top["updates_per_s"],
                      "deter256_peak_rss_mb": top and top["peak_rss_mb"]}))


if __name__ == "__main__":
    main()
