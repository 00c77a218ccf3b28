"""What limits the world-model agent's actor: refit an actor by behaviour cloning alone on frozen inputs, then
evaluate it closed loop on held-out seeds.

The inputs are a world-model run's: its replay's demo pool, its reward program, its encoder, its agent config.
The actor reads either the RSSM's posterior state (``--input state``: of the run's world model, or of a fresh one
trained on demo batches alone for ``--wm-updates`` updates, the cheap part of an agent update) or the BC
baseline's inputs (``--input tokens``: standardised frozen tokens + the previous xyz, no world model) or, between
the two, the world model's input embedding of the observation + the previous xyz (``--input embed``). Its head is
the agent's Actor (``--head actor``: truncated normal, NLL with the truncation's normaliser) or the same without
the normaliser (``--head nonorm``: agent.bc_truncated_nll=false). Fitting: features of ``--batches`` demo batches
of 16 x 50 (augmented copies, sampled latents, as the learner sees them), then ``--bc-updates`` AdamW updates
(1e-3, one-cycle, weight decay 1e-4) of 16 sequences each; evaluation: the actor's mode and the posterior's mode,
one episode per seed from ``--seed-base``, success at any step, the run's reward program for the returns.

Run:  python benchmarks/actor_refit.py RUN_DIR [--input state|tokens] [--head actor|nonorm] [--wm-updates N]
      [--seed 0] [--episodes 50]
Last line: JSON {run, input, head, wm_updates, seed, success_rate, success_ci95, stage_reached, bc_nll, ...}.
Cost on the 2-core machine at load 3-5: 10-15 min a cell (50 episodes ~8 min), plus ~1 s a world-model update.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


class RefitPolicy:
    """Eval-mode policy: the world model's posterior step on every observation, the refitted actor on the chosen
    input; the previous action fed back as the replay serves it (sim units and back)."""

    uses_proprio = False

    def __init__(self, wm, actor, mode: str, mu, sd, max_delta_m: float):
        import torch

        self.torch, self.wm, self.actor, self.mode = torch, wm, actor, mode
        self.mu, self.sd, self.max_delta_m = mu, sd, max_delta_m
        self.reset()

    def reset(self) -> None:
        self.state = self.wm.rssm.initial(1)
        self.prev = self.torch.zeros(1, 4)

    def act(self, feat, explore: bool):
        from robohorizon_nodes.data.action_space import as_replayed, to_sim
        from robohorizon_nodes.plan.rssm import embed_observation

        torch = self.torch
        with torch.no_grad():
            feat_t = torch.from_numpy(np.asarray(feat, np.float32))[None]
            embed = embed_observation(self.wm.encoder, feat_t, None)
            self.state, _ = self.wm.rssm.obs_step(self.state, self.prev, embed, None, sample=False)
            if self.mode == "state":
                x = self.wm.rssm.features(self.state)
            else:
                x = torch.cat([embed if self.mode == "embed" else feat_t.flatten(1), self.prev[:, :3]], -1)
            action = self.actor((x - self.mu) / self.sd).mode()[0].numpy()
        self.prev = torch.from_numpy(as_replayed(action, self.max_delta_m))[None]
        return to_sim(action, self.max_delta_m)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", help="a world-model run directory (robohorizon train --in-process --agent dreamer)")
    ap.add_argument("--input", choices=("state", "embed", "tokens"), default="state")
    ap.add_argument("--head", choices=("actor", "nonorm"), default="actor")
    ap.add_argument("--wm-updates", type=int, default=-1,
                    help="-1: the run's world model; N >= 0: a fresh one after N demo-only world-model updates")
    ap.add_argument("--bc-updates", type=int, default=2500)
    ap.add_argument("--batches", type=int, default=120, help="demo batches of 16 x 50 the actor is fitted on")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed-base", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0, help="the fit's seed: actor init, batches, fresh world model")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="with --wm-updates N: an agent config field of the fresh world model (e.g. encoder_units=1024)")
    a = ap.parse_args()
    for name in ("bc_updates", "batches", "episodes"):
        if getattr(a, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")

    import dataclasses

    import torch

    from robohorizon_nodes.act.behavior import Actor, bc_loss
    from robohorizon_nodes.act.learner import Learner
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.plan.rssm import embed_observation
    from robohorizon_nodes.recognize.contract import RewardProgram
    from robohorizon_nodes.results.run_dirs import RunDirError, open_world_model_run
    from robohorizon_nodes.results.run_eval import EVAL_SANDBOX_WALL_S, wilson_interval
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from robohorizon_nodes.sim.env import RoboHorizonEnv
    from robohorizon_nodes.train.collect import Collector
    from robohorizon_nodes.train.evaluate import check_disjoint, eval_seeds, evaluate
    from robohorizon_nodes.train.rewards import step_rewards

    torch.set_num_threads(1)
    torch.manual_seed(a.seed)
    t0 = time.time()
    try:
        info, run_learner, replay = open_world_model_run(a.run, "a world-model run is needed (its replay and world "
                                                                 "model)")
    except RunDirError as exc:
        ap.error(str(exc))
    cfg = run_learner.cfg
    if a.set:
        if a.wm_updates < 0:
            ap.error("--set changes a fresh world model: give --wm-updates N")
        from robohorizon_nodes.config import parse_override, with_overrides

        cfg = with_overrides(cfg, dict(parse_override(kv) for kv in a.set), where="--set")
    learner = run_learner if a.wm_updates < 0 else Learner(cfg, run_learner.feat_shape, seed=a.seed)
    wm = learner.world_model
    rng, gen = np.random.default_rng(a.seed), torch.Generator().manual_seed(a.seed)

    def tensors(b):
        return (torch.as_tensor(np.asarray(b["feat"], np.float32)), torch.as_tensor(b["action"]),
                torch.as_tensor(b["is_first"]))

    for u in range(max(a.wm_updates, 0)):
        b = replay.sample(16, 50, demo_only=True, rng=rng)
        feat, action, first = tensors(b)
        loss, m, _ = wm.loss(feat, action, torch.as_tensor(np.asarray(b["reward"], np.float32)), first, gen)
        learner._step(learner.wm_opt, loss, wm.parameters())
        if (u + 1) % 100 == 0:
            print(f"[world model] update {u + 1}/{a.wm_updates}: feat_loss {float(m['feat_loss']):.1f}, kl "
                  f"{float(m['kl']):.1f} ({time.time() - t0:.0f} s)", flush=True)
    wm.eval()

    inputs, actions, firsts, demos = [], [], [], []
    with torch.no_grad():
        for _ in range(a.batches):
            b = replay.sample(16, 50, demo_only=True, rng=rng)
            feat, action, first = tensors(b)
            n, t = feat.shape[:2]
            embed = embed_observation(wm.encoder, feat.flatten(0, 1), None).view(n, t, -1)
            if a.input == "state":
                post, _ = wm.rssm.observe(embed.transpose(0, 1), action.transpose(0, 1), first.transpose(0, 1), gen)
                inputs.append(wm.rssm.features(post))
            else:
                obs = embed if a.input == "embed" else feat.flatten(2)
                inputs.append(torch.cat([obs, action[..., :3]], -1).transpose(0, 1))
            actions.append(action), firsts.append(first), demos.append(torch.as_tensor(b["is_demo"]))
    x = torch.cat(inputs, 1)
    acts, firsts, demos = torch.cat(actions), torch.cat(firsts), torch.cat(demos)
    if a.input != "state":   # standardised per dimension, as the BC baseline's input
        mu, sd = x.flatten(0, 1).mean(0), x.flatten(0, 1).std(0) + 1e-3
    else:
        mu, sd = torch.zeros(x.shape[-1]), torch.ones(x.shape[-1])
    x = (x - mu) / sd
    print(f"[fit] {x.shape[1]} sequences of {x.shape[0]} steps ({x.shape[-1]} inputs) in {time.time() - t0:.0f} s",
          flush=True)
    actor = Actor(dataclasses.replace(cfg), x.shape[-1], acts.shape[-1])
    opt = torch.optim.AdamW(actor.parameters(), lr=1e-3, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=1e-3, total_steps=a.bc_updates)
    for u in range(a.bc_updates):
        idx = torch.randint(0, x.shape[1], (16,))
        loss, _ = bc_loss(actor, x[:, idx], acts[idx], demos[idx], firsts[idx], normalised=a.head == "actor")
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(actor.parameters(), 100.0)
        opt.step()
        sched.step()
        if (u + 1) % 500 == 0:
            print(f"[fit] update {u + 1}/{a.bc_updates}: NLL {float(loss.detach()):.2f}", flush=True)
    actor.eval()

    encoder = FrontEncoder.from_spec(info.mae, views=info.train_cfg.policy_views)
    sim_cfg = dataclasses.replace(info.sim_cfg, resolution=encoder.resolution)
    seeds = eval_seeds(a.seed_base, a.episodes)
    check_disjoint(seeds, info.demo_seeds, info.training_seeds)
    program = RewardProgram(info.reward_program.read_text(), backend=info.reward_source["backend"])
    recognize_cfg = load_section("recognize", overrides={"timeout_s": EVAL_SANDBOX_WALL_S})
    env = RoboHorizonEnv(info.task, sim_cfg)
    policy = RefitPolicy(wm, actor, a.input, mu, sd, sim_cfg.max_delta_m)
    collector = Collector(env, encoder, policy, max_steps=info.train_cfg.max_episode_steps,
                          rewards=step_rewards(program, recognize_cfg))
    try:
        result = evaluate(collector, seeds)
    finally:
        env.close()
    k = int(round(result["success_rate"] * result["episodes"]))
    row = {"run": str(info.run_dir), "task": info.task, "input": a.input, "head": a.head,
           "wm_updates": int(run_learner.updates) if a.wm_updates < 0 else a.wm_updates, "seed": a.seed,
           "set": a.set, "bc_updates": a.bc_updates, "batches": a.batches, "episodes": result["episodes"],
           "seeds": result["seeds"], "success_rate": result["success_rate"],
           "success_ci95": wilson_interval(k, result["episodes"]), "stage_reached": result["stage_reached"],
           "bc_nll": round(float(loss.detach()), 3), "elapsed_s": round(time.time() - t0, 1)}
    print(f"{a.input} / {a.head}: success {k}/{result['episodes']} (95% CI {row['success_ci95']}), stages "
          f"{result['stage_reached']}, {row['elapsed_s']:.0f} s")
    print(json.dumps(row))


if __name__ == "__main__":
    main()
