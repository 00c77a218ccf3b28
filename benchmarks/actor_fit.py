"""Teacher-forced fit of a world-model run's actor on its demos: does the actor reproduce the expert's next action
when the RSSM observes the demo itself?

For demo batches from the run's replay (the clean feature copy), the world model observes each sequence with the
demo's own previous actions, and the actor's mode on each posterior state (and, with agent.actor_obs or without
agent.actor_state, the observed tokens and previous xyz it reads) is compared with the expert's next action: xyz mean squared error in policy units ([-1, 1] = +-max_delta_m), gripper sign agreement on every step
and on the steps where the expert opens or closes the gripper. Once with the posterior latent sampled (as the
learner trains the actor) and once as its mode (as the policy acts in evaluation). A good fit here together with
a failing closed-loop evaluation says the actor leans on the demo's own action history, not on what it sees.

Run:  python benchmarks/actor_fit.py RUN_DIR [--batches 8] [--seed 7]
Last line: JSON {run, updates, sampled: {...}, mode: {...}, elapsed_s}.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def fit(learner, replay, batches: int, seed: int, sample_latent: bool) -> dict:
    import torch

    from robohorizon_nodes.act.actor_input import actor_input, observed
    from robohorizon_nodes.plan.rssm import embed_observation

    wm, actor, cfg = learner.world_model, learner.behavior.actor, learner.cfg
    rng = np.random.default_rng(seed)
    generator = torch.Generator().manual_seed(seed)
    xyz, agree, opens, closes = [], [], [], []
    with torch.no_grad():
        for _ in range(batches):
            b = replay.sample(16, 50, clean=True, demo_only=True, rng=rng)
            feat = torch.as_tensor(np.asarray(b["feat"], np.float32))
            action = torch.as_tensor(b["action"])
            first = torch.as_tensor(b["is_first"])
            n, t = feat.shape[:2]
            embed = embed_observation(wm.encoder, feat.flatten(0, 1), None).view(n, t, -1)
            state, feats = wm.rssm.initial(n), []
            for k in range(t):
                keep = (~first[:, k]).float()
                state = {key: v * keep.view(-1, *([1] * (v.ndim - 1))) for key, v in state.items()}
                state, _ = wm.rssm.obs_step(state, action[:, k] * keep[:, None], embed[:, k], generator, sample_latent)
                feats.append(wm.rssm.features(state))
            obs = observed(wm.encoder, feat, action) if cfg.actor_reads_obs else None   # agent.actor_obs's input
            pred = actor(actor_input(torch.stack(feats, 1), obs, cfg.actor_state)).mode()[:, :-1]   # a for s_t ...
            target = action[:, 1:]                                      # ... against the expert's a_t
            valid = ~first[:, 1:]
            same = torch.sign(pred[..., 3]) == torch.sign(target[..., 3])
            prev_grip = action[:, :-1, 3]
            xyz.append(((pred[..., :3] - target[..., :3]) ** 2).mean(-1)[valid])
            agree.append(same[valid].float())
            opens.append(same[valid & (target[..., 3] > 0) & (prev_grip < 0)].float())
            closes.append(same[valid & (target[..., 3] < 0) & (prev_grip > 0)].float())
    cat = lambda parts: torch.cat(parts)  # noqa: E731
    return {"xyz_mse": round(float(cat(xyz).mean()), 4), "gripper_agree": round(float(cat(agree).mean()), 3),
            "agree_at_expert_opens": round(float(cat(opens).mean()), 3), "expert_opens": int(len(cat(opens))),
            "agree_at_expert_closes": round(float(cat(closes).mean()), 3), "expert_closes": int(len(cat(closes)))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", help="a world-model run directory (robohorizon train --in-process --agent dreamer)")
    ap.add_argument("--batches", type=int, default=8, help="demo batches of 16 x 50 steps")
    ap.add_argument("--seed", type=int, default=7, help="seed of the batches and of the sampled latents")
    a = ap.parse_args()
    if a.batches < 1:
        ap.error(f"--batches must be >= 1, got {a.batches}")

    import torch

    torch.set_num_threads(1)
    from robohorizon_nodes.results.run_dirs import RunDirError, open_world_model_run

    t0 = time.time()
    try:
        info, learner, replay = open_world_model_run(a.run, "only a world-model run has an actor on RSSM states")
    except RunDirError as exc:
        ap.error(str(exc))
    result = {"run": str(info.run_dir), "updates": int(learner.updates)}
    for name, sample_latent in (("sampled", True), ("mode", False)):
        result[name] = fit(learner, replay, a.batches, a.seed, sample_latent)
        r = result[name]
        print(f"latent {name:7s}: xyz MSE {r['xyz_mse']:.3f}, gripper agrees {100 * r['gripper_agree']:.0f}%, at the "
              f"expert's {r['expert_opens']} opens {100 * r['agree_at_expert_opens']:.0f}%, at its "
              f"{r['expert_closes']} closes {100 * r['agree_at_expert_closes']:.0f}%", flush=True)
    result["elapsed_s"] = round(time.time() - t0, 1)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
