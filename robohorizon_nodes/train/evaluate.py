"""Success rate of the front-view policy over held-out seeds (eval mode: the actor's mean, no exploration).

    result = evaluate(collector, seeds=eval_seeds(10_000, 50))
    # {"episodes": 50, "success_rate": 0.42, "return_mean": ..., "max_stage_mean": ..., "stage_reached": [...],
    #  "per_episode": [{"seed", "return", "success", "steps", "max_stage"}, ...]}

An episode counts as a success if any step succeeds (MV-MWM); it runs to the task's step limit otherwise.
``stage_reached[k]`` is the share of episodes that completed at least k + 1 stages (from the simulator's stage
column), so a 0% success rate still shows where the stage curve stops. Seeds are ``eval_seed_base + i``: demos
use 0..N-1 (``robohorizon demos``), so evaluation never replays a start state the actor was cloned on.
"""

from __future__ import annotations

import numpy as np

from robohorizon_nodes.train.collect import Collector, episode_summary


def eval_seeds(base: int, count: int) -> list[int]:
    return [int(base) + i for i in range(int(count))]


def check_disjoint(eval_seed_list, demo_seed_list) -> None:
    """ValueError when an evaluation seed is also a demo seed."""
    shared = sorted(set(eval_seed_list) & set(int(s) for s in demo_seed_list))
    if shared:
        raise ValueError(f"evaluation seeds overlap demo seeds: {shared[:10]}")


def evaluate(collector: Collector, seeds: list[int], num_stages: int | None = None) -> dict:
    """Run one eval-mode episode per seed with ``collector`` (its reward_fn gives the returns)."""
    per_episode = [episode_summary(collector.run_episode(seed, explore=False)) for seed in seeds]
    num_stages = int(num_stages if num_stages is not None else collector.env.task.spec.horizon)
    return summarize(per_episode, seeds, num_stages)


def summarize(per_episode: list[dict], seeds: list[int], num_stages: int) -> dict:
    """The evaluation result (module docstring) of ``episode_summary`` dicts, one per seed of ``seeds``."""
    stages = np.array([e["max_stage"] for e in per_episode])
    return {
        "episodes": len(per_episode),
        "success_rate": float(np.mean([e["success"] for e in per_episode])) if per_episode else 0.0,
        "return_mean": float(np.mean([e["return"] for e in per_episode])) if per_episode else 0.0,
        "max_stage_mean": float(stages.mean()) if per_episode else 0.0,
        "stage_reached": [float(np.mean(stages >= k)) for k in range(1, num_stages + 1)],
        "steps_mean": float(np.mean([e["steps"] for e in per_episode])) if per_episode else 0.0,
        "seeds": [int(seeds[0]), int(seeds[-1])] if seeds else [],
        "per_episode": per_episode,
    }
