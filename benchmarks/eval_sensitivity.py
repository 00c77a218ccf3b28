"""How far a 50-seed success rate moves when a trained actor's weights move a little at random: the noise floor
under which two arms' difference says nothing about training.

Each draw adds Gaussian noise to every tensor of the run's actor, scaled to that tensor's RMS times ``--sigma``
(so each tensor moves by ~sigma of its size; 500 updates at actor_lr 1e-5 after the one-cycle moved the joint
actor by 0.4%, measured from two checkpoints), then evaluates the policy on the same held-out seeds as the
unperturbed draw 0. Per draw: success, and the seeds it loses and gains against draw 0 — a random move flips
seeds both ways; a training change that flips them mostly one way is a real difference (benchmarks/paired_evals.py
tests that).

Run:  python benchmarks/eval_sensitivity.py RUN_DIR [--sigma 0.004] [--draws 3] [--episodes 50] [--seed-base 10000]
Last line: JSON {run, sigma, episodes, success: [draw 0, draw 1, ...], lost: [...], gained: [...], ...}.
Cost: one evaluation per draw (50 phone_on_base episodes: ~4 min on the 2-core machine, ~8 min beside two runs).
"""

from __future__ import annotations

import argparse
import json
import time

import torch


def actor_module(learner) -> torch.nn.Module:
    """The module that maps inputs to actions: the joint agent's behaviour actor, or the BC baseline's actor."""
    behavior = getattr(learner, "behavior", None)
    return behavior.actor if behavior is not None else learner.actor


@torch.no_grad()
def perturb(module: torch.nn.Module, sigma: float, generator: torch.Generator) -> float:
    """Add N(0, (sigma * rms)^2) to every floating tensor; the relative change of the whole module."""
    moved = total = 0.0
    for p in module.parameters():
        rms = p.detach().float().pow(2).mean().sqrt()
        noise = torch.randn(p.shape, generator=generator) * sigma * rms
        p.add_(noise.to(p.dtype))
        moved += float(noise.pow(2).sum())
        total += float(p.detach().float().pow(2).sum())
    return (moved / max(total, 1e-12)) ** 0.5


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("run_dir")
    ap.add_argument("--sigma", type=float, default=0.004, help="noise per tensor, as a fraction of its RMS")
    ap.add_argument("--draws", type=int, default=3, help="perturbed draws after the unperturbed draw 0")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed-base", type=int, default=10_000)
    ap.add_argument("--noise-seed", type=int, default=0)
    a = ap.parse_args(argv)
    if a.sigma <= 0 or a.draws < 1 or a.episodes < 1:
        ap.error("--sigma must be > 0, --draws and --episodes >= 1")

    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.recognize.contract import RewardProgram
    from robohorizon_nodes.results.run_dirs import read_run
    from robohorizon_nodes.results.run_eval import EVAL_SANDBOX_WALL_S, wilson_interval
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from robohorizon_nodes.train.agent_kinds import agent_kind
    from robohorizon_nodes.train.evaluate import check_disjoint, eval_seeds, evaluate
    from robohorizon_nodes.train.run_collector import open_collector
    from paired_evals import flips   # benchmarks/, the script's own folder

    torch.set_num_threads(1)
    info = read_run(a.run_dir)
    seeds = eval_seeds(a.seed_base, a.episodes)
    check_disjoint(seeds, info.demo_seeds, info.training_seeds)
    encoder = FrontEncoder.from_spec(info.mae, views=info.train_cfg.policy_views)
    kind = agent_kind(info.agent)
    program = RewardProgram(info.reward_program.read_text(), backend=info.reward_source["backend"])
    recognize_cfg = load_section("recognize", overrides={"timeout_s": EVAL_SANDBOX_WALL_S})
    generator = torch.Generator().manual_seed(a.noise_seed)
    outcomes, rows = [], []
    print(f"{a.run_dir}: {info.agent} on {info.task}, {a.episodes} seeds from {a.seed_base}, sigma {a.sigma}")
    print(f"{'draw':>4} {'moved':>8} {'success':>8} {'95% CI':>14} {'lost':>5} {'gained':>6} {'eval s':>7}")
    for draw in range(a.draws + 1):
        learner = kind.learner_class.load(info.checkpoint)
        moved = perturb(actor_module(learner), a.sigma, generator) if draw > 0 else 0.0
        policy = kind.policy_of(learner, info.sim_cfg.max_delta_m)
        collector = open_collector(info.task, info.sim_cfg, encoder, policy, program, recognize_cfg,
                                   info.train_cfg.max_episode_steps)
        t0 = time.monotonic()
        try:
            result = evaluate(collector, seeds)
        finally:
            collector.env.close()
        ok = [bool(e["success"]) for e in result["per_episode"]]
        outcomes.append(ok)
        lost, gained = flips(outcomes[0], ok)
        ci = wilson_interval(sum(ok), len(ok))
        rows.append({"draw": draw, "moved": round(moved, 5), "success": result["success_rate"], "ci95": ci,
                     "lost": lost, "gained": gained, "eval_s": round(time.monotonic() - t0, 1)})
        print(f"{draw:>4} {moved:>8.4f} {result['success_rate']:>8.2f} {f'{ci[0]:.2f}-{ci[1]:.2f}':>14} "
              f"{lost:>5} {gained:>6} {rows[-1]['eval_s']:>7.0f}", flush=True)
    print(json.dumps({"run": str(a.run_dir), "agent": info.agent, "task": info.task, "sigma": a.sigma,
                      "episodes": a.episodes, "seed_base": a.seed_base, "noise_seed": a.noise_seed,
                      "success": [r["success"] for r in rows], "moved": [r["moved"] for r in rows],
                      "lost": [r["lost"] for r in rows], "gained": [r["gained"] for r in rows],
                      "draws": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
