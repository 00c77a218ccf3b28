"""How ``agent.bc_scale`` mixes the joint actor's two gradients on a trained run's own replay batches: the
imagination term's (the actor-critic's return) and the BC term's, their sizes and angle, and the mixed gradient's
norm at each scale asked against ``agent.grad_clip`` — so whether the imagination term moves the actor at all, and
whether changing the scale mid-run also changes the step size (while the clip binds, Adam sees the same clipped norm
at any scale; once it does not, its second-moment estimate from the old scale shrinks or grows the steps for ~1/(1 -
beta2) updates).

Each batch runs the learner's own update with every optimiser step taken out (nothing trains) and the random state
of its imagination restored, once with the BC term's weight at 0 and once at 1, so the two gradients come from the
same imagined rollouts: g_imag, and g_bc as their difference. The mixed gradient at scale s is g_imag + s * g_bc.

Run:  python benchmarks/actor_grad_mix.py RUN_DIR [--batches 4] [--scales 1000 100 10 1] [--seed 0]
Last line: JSON {run, updates, batches, imag_norm, bc_norm, cos, mixed_norm: {scale: median}, clip, clip_binds:
{scale: fraction of batches}, imag_share: {scale: median |g_imag| / |mixed|}}.
Cost: two learner updates' forward and backward per batch (~3-6 s each for a cpu-preset run on one core).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time

import numpy as np
import torch


def actor_gradient(learner, batch: dict, bc_weight: float, rng_state: torch.Tensor) -> torch.Tensor:
    """The flattened gradient of the actor's loss (imagination + bc_weight * BC) on ``batch``; nothing is stepped."""
    captured = {}
    params = list(learner.behavior.actor.parameters())

    def capture(actor_loss, critic_loss):
        grads = torch.autograd.grad(actor_loss, params, allow_unused=True)
        captured["g"] = torch.cat([(torch.zeros_like(p) if g is None else g).flatten() for p, g in zip(params, grads)])
        return True

    learner.cfg = dataclasses.replace(learner.cfg, bc_scale=bc_weight, slow_target_every=10 ** 9)  # no target copy
    learner.generator.set_state(rng_state)
    norm_state = learner.behavior.norm_state()
    # the update moves running statistics (the encoder's token standardisation) and counters: both calls must see
    # the same ones
    buffers = {name: b.detach().clone() for name, b in learner.world_model.named_buffers()}
    counters = (learner.updates, learner.skipped_updates)
    learner._step = lambda opt, loss, params_: True          # no world-model step
    learner._actor_critic_step = capture                     # no actor or critic step: the gradient only
    try:
        learner.update(batch)
    finally:
        del learner._step, learner._actor_critic_step        # back to the class's methods
        learner.behavior.restore_norm_state(norm_state)
        with torch.no_grad():
            for name, b in learner.world_model.named_buffers():
                b.copy_(buffers[name])
        learner.updates, learner.skipped_updates = counters
    if "g" not in captured:
        raise RuntimeError("the update skipped its actor step (a non-finite loss); no gradient to measure")
    return captured["g"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("run_dir")
    ap.add_argument("--batches", type=int, default=4)
    ap.add_argument("--scales", type=float, nargs="+", default=[1000.0, 100.0, 10.0, 1.0])
    ap.add_argument("--seed", type=int, default=0, help="batch sampling seed")
    a = ap.parse_args(argv)
    if a.batches < 1 or any(s < 0 for s in a.scales):
        ap.error("--batches must be >= 1 and --scales >= 0")

    from robohorizon_nodes.results.run_dirs import RunDirError, open_world_model_run

    torch.set_num_threads(1)
    t0, rng = time.time(), np.random.default_rng(a.seed)
    try:
        info, learner, replay = open_world_model_run(a.run_dir, "only the joint agent has an imagination term")
    except RunDirError as exc:
        ap.error(str(exc))
    imag, bc, cos, mixed = [], [], [], {s: [] for s in a.scales}
    print(f"{a.run_dir}: {learner.updates} updates, bc_scale as trained {learner.cfg.bc_scale:g}, "
          f"grad_clip {learner.cfg.grad_clip:g}, {len(replay)} episodes in the replay")
    for i in range(a.batches):
        batch = replay.sample(rng=rng)
        state = learner.generator.get_state()
        g_imag = actor_gradient(learner, batch, 0.0, state)
        g_bc = actor_gradient(learner, batch, 1.0, state) - g_imag
        imag.append(float(g_imag.norm()))
        bc.append(float(g_bc.norm()))
        cos.append(float(torch.nn.functional.cosine_similarity(g_imag, g_bc, dim=0)))
        for s in a.scales:
            mixed[s].append(float((g_imag + s * g_bc).norm()))
        print(f"batch {i + 1}/{a.batches}: |g_imag| {imag[-1]:.3g}, |g_bc| {bc[-1]:.3g}, cos {cos[-1]:+.3f}, "
              + ", ".join(f"|mixed @ {s:g}| {mixed[s][-1]:.3g}" for s in a.scales), flush=True)
    clip = float(learner.cfg.grad_clip)
    med = statistics.median
    result = {"run": str(info.run_dir), "updates": int(learner.updates), "batches": a.batches,
              "imag_norm": med(imag), "bc_norm": med(bc), "cos": med(cos),
              "mixed_norm": {f"{s:g}": med(v) for s, v in mixed.items()}, "clip": clip,
              "clip_binds": {f"{s:g}": sum(x > clip for x in v) / len(v) for s, v in mixed.items()},
              "imag_share": {f"{s:g}": med([i_ / m for i_, m in zip(imag, v)]) for s, v in mixed.items()},
              "elapsed_s": round(time.time() - t0, 1)}
    print(f"median |g_imag| {result['imag_norm']:.3g}, |g_bc| {result['bc_norm']:.3g}, cos {result['cos']:+.3f}; "
          "clip binds (share of batches): " + ", ".join(f"{k}: {v:.0%}" for k, v in result["clip_binds"].items()))
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
