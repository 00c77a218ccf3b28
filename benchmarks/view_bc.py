"""BC alone on the frozen tokens of a chosen set of cameras, evaluated closed loop on held-out seeds.

    python benchmarks/view_bc.py --mae MAE_DIR --demos DEMOS_DIR --views front,wrist [--updates 2500] [--seed 0]
        [--episodes 50] [--seed-base 10000] [--copies 4] [--out FILE.json]

The paper's agent, and the project's, acts from the front camera alone. Near a small object the front view's
tokens place the gripper only to a centimetre or two (``feature_probe.py --offset``), the wrist view's to a
millimetre or two; this measures what that is worth to a policy: the project's BC network, loss and optimiser
(``act/bc_agent.py``, its ``bc`` config: flattened standardised tokens + the previous xyz, one-cycle AdamW) trained
on the tokens of every camera in ``--views`` side by side (each view encoded alone by KMV-MAE ``encode_view``, the
others masked; the token rows of the views stacked), then acting in the simulator from the same cameras.

Its own pipeline, the same for every ``--views``: ``--copies`` shift + brightness/contrast copies of each view
beside the clean frame (``data/augment.py``, the replay's augmentation, drawn per view), features encoded once;
batches of 16 sequences of 50 steps drawn as the replay draws them (a uniform start, continued into further
demos), one copy per sequence. So ``--views front`` is the control arm of the same code, close to
``robohorizon train --agent bc`` (same network, loss, schedule and augmentation; its own draws). Reading the
wrist camera departs from the paper; the trainer does it with ``--set 'policy_views=[front, wrist]'``
(``train.policy_views``, for BC alone and the joint agent), which gave stack_wine 62% where this script gave 60%
(same encoder, demos and held-out seeds: 8 lost / 9 gained). This script stays the record of the rows measured with it.
Last line: JSON {views, seed, updates, success_rate, success_ci95, grasp_rate, per_episode, ...}.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

SEQ_LEN = 50
BATCH = 16


def encode_views(model, images_by_view: list[np.ndarray], views: list[int], batch: int = 64) -> np.ndarray:
    """Per view (n, H, W, 3) uint8 -> (n, N * len(views), D) float32: each view's tokens, stacked in order (the
    trainer's own ``FrontEncoder.encode_views``, views by VIEW_NAMES index)."""
    from robohorizon_nodes.data.episode import VIEW_NAMES
    from robohorizon_nodes.sense.front_encoder import FrontEncoder

    return FrontEncoder(model, views=[VIEW_NAMES[v] for v in views], batch=batch).encode_views(images_by_view)


def demo_features(model, store, views: list[int], copies: int, replay_cfg, max_delta_m: float) -> list[dict]:
    """Per demo: feat (copies + 1, T, N * V, D) float16, action (T, 4) policy units as the replay serves them."""
    from robohorizon_nodes.data.action_space import to_policy
    from robohorizon_nodes.data.augment import shifted_jittered_copies

    out = []
    for i in range(len(store)):
        ep = store.load(i)
        per_copy = []
        rng = np.random.default_rng([replay_cfg.augment_seed, i])
        by_view = []
        for v in views:
            clean = ep.images[:, v]
            aug = shifted_jittered_copies(clean, copies, replay_cfg.shift_pad_px, replay_cfg.brightness_delta,
                                          replay_cfg.contrast_range, rng)
            by_view.append(np.concatenate([clean[None], aug]))          # (C, T, H, W, 3)
        for c in range(copies + 1):
            per_copy.append(encode_views(model, [bv[c] for bv in by_view], views).astype(np.float16))
        action = np.zeros((len(ep), 4), np.float32)
        action[1:] = to_policy(ep.action[:-1], max_delta_m)
        out.append({"feat": np.stack(per_copy), "action": action})
        print(f"  demo {i + 1}/{len(store)} encoded", end="\r", flush=True)
    print()
    return out


def sample(demos: list[dict], rng: np.random.Generator) -> dict:
    """16 sequences of 50 steps as the replay draws them (``prioritize_ends`` off): a uniform start in a random
    demo, continued from the first step of further random demos (``is_first`` there), one copy per sequence. Every
    step is covered about equally often; a start limited to len - 50 would starve each demo's first steps, the
    approach to the object (measured: 0 of 50 held-out episodes reached the rubbish that way)."""
    feats = np.empty((BATCH, SEQ_LEN, *demos[0]["feat"].shape[2:]), np.float32)
    actions = np.empty((BATCH, SEQ_LEN, 4), np.float32)
    firsts = np.zeros((BATCH, SEQ_LEN), bool)
    for row in range(BATCH):
        copy = int(rng.integers(demos[0]["feat"].shape[0]))
        d = demos[int(rng.integers(len(demos)))]
        start, t0 = int(rng.integers(d["action"].shape[0])), 0
        while t0 < SEQ_LEN:
            n = min(d["action"].shape[0] - start, SEQ_LEN - t0)
            feats[row, t0:t0 + n] = d["feat"][copy, start:start + n]
            actions[row, t0:t0 + n] = d["action"][start:start + n]
            firsts[row, t0] = start == 0
            t0 += n
            d, start = demos[int(rng.integers(len(demos)))], 0
    return {"feat": feats, "action": actions, "is_first": firsts}


def evaluate(model, policy, task: str, views: list[int], view_names: list[str], resolution: int, seeds: list[int],
             max_delta_m: float) -> list[dict]:
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.sim.env import RoboHorizonEnv

    env = RoboHorizonEnv(task, load_section("sim", preset="cpu", overrides={"resolution": resolution}))
    results = []
    try:
        for n, seed in enumerate(seeds):
            obs, info = env.reset(seed=seed)
            policy.reset()
            success, stage, steps = bool(info["success"]), int(info["stage"]), 0
            done = success
            while not done:
                feat = encode_views(model, [obs[name][None] for name in view_names], views)[0]
                obs, _, terminated, truncated, info = env.step(policy.act(feat, explore=False))
                steps += 1
                success |= bool(info["success"])
                stage = max(stage, int(info["stage"]))
                done = terminated or truncated
            results.append({"seed": seed, "success": success, "max_stage": stage, "steps": steps})
            print(f"  episode {n + 1}/{len(seeds)} seed {seed}: {'success' if success else 'fail'}, stage {stage}, "
                  f"{steps} steps; so far {sum(r['success'] for r in results)}/{len(results)}", flush=True)
    finally:
        env.close()
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--mae", required=True, help="a `robohorizon pretrain` run (its checkpoint.pt)")
    ap.add_argument("--demos", required=True, help="demo store at the encoder's resolution")
    ap.add_argument("--views", default="front", help="comma-separated cameras the policy reads (default front)")
    ap.add_argument("--updates", type=int, default=2500, help="BC updates (default 2500, BC alone's)")
    ap.add_argument("--seed", type=int, default=0, help="training seed (network init, batches)")
    ap.add_argument("--episodes", type=int, default=50, help="held-out episodes (default 50)")
    ap.add_argument("--seed-base", type=int, default=10000, help="first held-out scene seed (default 10000)")
    ap.add_argument("--copies", type=int, default=4, help="augmented copies per frame beside the clean one")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args(argv)

    import torch

    from robohorizon_nodes.act.bc_agent import BCLearner, BCPolicy
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.data.episode import VIEW_NAMES
    from robohorizon_nodes.data.episode_store import EpisodeStore
    from robohorizon_nodes.results.run_eval import wilson_interval
    from robohorizon_nodes.sense.representation import load_representation

    torch.set_num_threads(a.threads)
    names = [v.strip() for v in a.views.split(",") if v.strip()]
    bad = [v for v in names if v not in VIEW_NAMES]
    if not names or bad or len(set(names)) != len(names):
        ap.error(f"--views {a.views!r}: give distinct names from {', '.join(VIEW_NAMES)}")
    if not (Path(a.mae) / "checkpoint.pt").is_file():
        ap.error(f"--mae {a.mae}: no checkpoint.pt")
    if not (Path(a.demos) / "meta" / "info.json").is_file():
        ap.error(f"--demos {a.demos}: not an episode store")
    views = [VIEW_NAMES.index(v) for v in names]
    t0 = time.time()
    model = load_representation(a.mae).eval()
    store = EpisodeStore(a.demos, create=False)
    task = store.load(0, with_images=False).task
    res = int(model.cfg.resolution)
    print(f"{task}: BC on {'+'.join(names)} tokens of {a.mae} ({res} px), {len(store)} demos, seed {a.seed}",
          flush=True)
    max_delta_m = float(load_section("sim", preset="cpu").max_delta_m)
    demos = demo_features(model, store, views, a.copies, load_section("replay", preset="cpu"), max_delta_m)
    feat_shape = demos[0]["feat"].shape[2:]
    encode_s = time.time() - t0
    cfg = load_section("bc", preset="cpu", overrides={"schedule_updates": a.updates})
    learner = BCLearner(cfg, feat_shape, a.seed)
    rng = np.random.default_rng(a.seed)
    t1 = time.time()
    for u in range(a.updates):
        m = learner.update(sample(demos, rng))
        if (u + 1) % 250 == 0:
            print(f"  update {u + 1}/{a.updates}: bc_loss {m['bc_loss']:.3f} bc_mse {m['bc_mse']:.4f} "
                  f"({(time.time() - t1) / (u + 1) * 1000:.0f} ms each)", flush=True)
    train_s = time.time() - t1
    policy = BCPolicy(cfg, feat_shape, max_delta_m, a.seed)
    policy.load_weights(learner.export_policy())
    t2 = time.time()
    seeds = list(range(a.seed_base, a.seed_base + a.episodes))
    per = evaluate(model, policy, task, views, names, res, seeds, max_delta_m)
    k = sum(r["success"] for r in per)
    out = {"task": task, "views": names, "mae": a.mae, "demos": a.demos, "resolution": res, "seed": a.seed,
           "updates": a.updates, "copies": a.copies, "feat_shape": list(feat_shape), "episodes": len(per),
           "seeds": [seeds[0], seeds[-1]], "success_rate": k / len(per), "success_ci95": wilson_interval(k, len(per)),
           "grasp_rate": sum(r["max_stage"] >= 1 for r in per) / len(per), "final_bc_loss": m["bc_loss"],
           "encode_s": round(encode_s), "train_s": round(train_s), "eval_s": round(time.time() - t2),
           "per_episode": per}
    print(f"{task} {'+'.join(names)} seed {a.seed}: success {100 * out['success_rate']:.0f}% "
          f"({100 * out['success_ci95'][0]:.0f}-{100 * out['success_ci95'][1]:.0f}), grasp "
          f"{100 * out['grasp_rate']:.0f}%; encode {out['encode_s']} s, train {out['train_s']} s, "
          f"eval {out['eval_s']} s")
    line = json.dumps(out)
    if a.out:
        Path(a.out).write_text(line + "\n")
    print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
