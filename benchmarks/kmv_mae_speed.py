"""KMV-MAE training speed and peak memory for the `cpu` and `paper` presets of config/sense.yaml, side by side.

Each preset runs in its own child process (so each peak RSS is that preset's alone): one warm-up train step
(forward + backward + AdamW) on a random uint8 batch of the preset's shape (batch, T frames, 4 views, resolution),
then timed steps; then the same for a control batch (the batch cut into single frames, front view fully visible:
``control_batch_fraction`` of the training batches).
Run:  python benchmarks/kmv_mae_speed.py [--threads 2] [--steps 5] [--presets cpu paper] [--device auto|cpu|cuda]
``--device`` is the pretrainer's setting (sense.device): the model and the batch live there, masks are drawn on the
CPU as in training; on CUDA each timing waits for the device, and the peak GPU memory is reported.
Last line: JSON {preset: {samples_per_s, steps_per_s, peak_rss_mb, device, batch, frames, resolution, ...}}.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time


def measure(preset: str, steps: int, threads: int, device_spec: str) -> dict:
    import torch

    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.sense import config as _  # noqa: F401
    from robohorizon_nodes.sense.kmv_mae import KMVMAE
    from robohorizon_nodes.sense.masking import control_setting
    from robohorizon_nodes.torch_device import resolve_device

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    device = resolve_device(device_spec)
    cfg = load_section("sense", preset=preset)
    model = KMVMAE(cfg).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.learning_rate)
    g = torch.Generator().manual_seed(0)
    images = torch.randint(0, 256, (cfg.batch_size, cfg.frames, 4, cfg.resolution, cfg.resolution, 3),
                           dtype=torch.uint8, generator=g)
    rewards = torch.rand(cfg.batch_size, cfg.frames, generator=g)

    frames, frame_rewards, control_keep = control_setting(images, rewards, model.views, model.tokens)
    images, rewards, frames, frame_rewards = (x.to(device) for x in (images, rewards, frames, frame_rewards))

    def sync():
        if device.type == "cuda":
            torch.cuda.synchronize(device)

    def step(control: bool):
        if control:
            out = model(frames, frame_rewards, keep=control_keep)
        else:
            out = model(images, rewards, generator=g)
        opt.zero_grad(set_to_none=True)
        out["loss"].backward()
        opt.step()

    def timed(control: bool) -> float:
        step(control)  # warm-up: allocator and kernels
        sync()
        t0 = time.perf_counter()
        for _ in range(steps):
            step(control)
        sync()
        return time.perf_counter() - t0

    dt = timed(False)
    dt_control = timed(True)
    return {"samples_per_s": round(steps * cfg.batch_size / dt, 2), "steps_per_s": round(steps / dt, 3),
            "control_steps_per_s": round(steps / dt_control, 3),
            "control_over_view_tube_step_time": round(dt_control / dt, 2),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
            "device": str(device), "torch": torch.__version__,
            "peak_gpu_mb": (round(torch.cuda.max_memory_allocated(device) / 2**20, 1) if device.type == "cuda"
                            else None),
            "batch": cfg.batch_size, "frames": cfg.frames, "resolution": cfg.resolution, "width": cfg.width,
            "encoder_depth": cfg.encoder_depth, "decoder_depth": cfg.decoder_depth,
            "params_m": round(sum(p.numel() for p in model.parameters()) / 1e6, 2), "timed_steps": steps,
            "threads": threads}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads per preset run")
    ap.add_argument("--steps", type=int, default=5, help="timed train steps for the cpu preset")
    ap.add_argument("--paper-steps", type=int, default=2, help="timed train steps for the paper preset (slow)")
    ap.add_argument("--presets", nargs="+", default=["cpu", "paper"])
    ap.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda or cuda:<index>")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # child mode: measure one preset, print its JSON
    args = ap.parse_args()
    if args.one:
        print(json.dumps(measure(args.one, args.steps, args.threads, args.device)))
        return 0
    results = {"load_average_1min_before": round(os.getloadavg()[0], 2)}  # the machine is shared: context
    for preset in args.presets:
        steps = args.paper_steps if preset == "paper" else args.steps
        proc = subprocess.run([sys.executable, __file__, "--one", preset, "--steps", str(steps),
                               "--threads", str(args.threads), "--device", args.device], capture_output=True, text=True)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return proc.returncode
        results[preset] = json.loads(proc.stdout.strip().splitlines()[-1])
        r = results[preset]
        gpu = f"  peak GPU {r['peak_gpu_mb']:7.1f} MB" if r["peak_gpu_mb"] is not None else ""
        print(f"{preset:>6} on {r['device']}: {r['samples_per_s']:8.2f} samples/s  {r['steps_per_s']:6.3f} steps/s  "
              f"peak RSS {r['peak_rss_mb']:7.1f} MB{gpu}  (batch {r['batch']}, T={r['frames']}, {r['resolution']} px, "
              f"D={r['width']}, {r['encoder_depth']}/{r['decoder_depth']} layers, {r['params_m']} M params); "
              f"control batch {r['control_steps_per_s']:6.3f} steps/s "
              f"(x{r['control_over_view_tube_step_time']} step time)")
    results["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
