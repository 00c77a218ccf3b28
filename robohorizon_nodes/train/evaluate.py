"""Success rate of the front-view policy over held-out seeds (eval mode: the actor's mean, no exploration).

    result = evaluate(collector, seeds=eval_seeds(10_000, 50))
    # {"episodes": 50, "success_rate": 0.42, "return_mean": ..., "max_stage_mean": ..., "stage_reached": [...],
    #  "per_episode": [{"seed", "return", "success", "steps", "max_stage"}, ...]}

An episode counts as a success if any step succeeds (MV-MWM); it runs to the task's step limit otherwise.
``stage_reached[k]`` is the share of episodes that completed at least k + 1 stages (from the simulator's stage
column), so a 0% success rate still shows where the stage curve stops. Seeds are ``eval_seed_base + i``: demos
use 0..N-1 (``robohorizon demos``) and online training episodes ``train_seed_base + i`` (the one-process loop) or
``seed_base + episode_id`` (each graph actor), so evaluation never replays a start state the agent learned from;
:func:`check_disjoint` raises when it would.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from robohorizon_nodes.data.episode import Episode, episode_summary
from robohorizon_nodes.train.collect import Collector


def eval_seeds(base: int, count: int) -> list[int]:
    return [int(base) + i for i in range(int(count))]


def _members(seeds):
    """A container for fast ``in``: a ``range`` stays one (training seed ranges can be 10^5 long)."""
    return seeds if isinstance(seeds, range) else {int(s) for s in seeds}


def check_disjoint(eval_seed_list, demo_seed_list, training_seed_list=()) -> None:
    """ValueError when an evaluation seed is also a demo seed or the seed of an online training episode
    (``training_seed_list``: any iterable of ints, or a ``range``)."""
    for what, seeds in (("demo seeds", demo_seed_list), ("training-episode seeds", training_seed_list)):
        pool = _members(seeds)
        shared = sorted({int(s) for s in eval_seed_list if int(s) in pool})
        if shared:
            raise ValueError(f"evaluation seeds overlap {what}: {shared[:10]}"
                             + (f" (+{len(shared) - 10} more)" if len(shared) > 10 else ""))


def evaluate(collector: Collector, seeds: list[int], num_stages: int | None = None,
             on_episode: Callable[[int, Episode], None] | None = None) -> dict:
    """Run one eval-mode episode per seed with ``collector`` (its rewards give the returns);
    ``on_episode(i, episode)`` sees each finished Episode (rollout videos)."""
    per_episode = []
    for i, seed in enumerate(seeds):
        episode = collector.run_episode(seed, explore=False)
        if on_episode is not None:
            on_episode(i, episode)
        per_episode.append(episode_summary(episode))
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
