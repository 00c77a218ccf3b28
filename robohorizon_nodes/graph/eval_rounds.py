"""Periodic evaluation in graph mode: when the eval actor (actor_node ``mode:=eval`` with ``eval_dir``) runs which
seed on which weights, and the record each round leaves (the same
record as the one-process loop's periodic evaluation, train/loop.py, so both kinds of run plot alike).

    rounds = EvalRounds(run_dir / "eval", PolicyVersionLog(...), train_cfg, num_stages=task.spec.horizon)
    seed = rounds.next_seed(newest_version, swap)   # at a reset: None = nothing due, wait
    row = rounds.record(episode_summary(episode))    # at an episode's end: the record when the round is complete

A round is due when the newest policy version the actor holds is newer than the last one evaluated and the
learner had taken at least ``train.eval_every`` more env steps when it published it (policy_versions.py; the
one-process loop's rule: first at ``eval_every``). The round then swaps that version in and keeps it for all its
``train.eval_episodes`` episodes, on seeds ``train.eval_seed_base + i`` (i = 0..K-1: the loop's held-out seeds, the
same every round, so rounds compare the policy and not the start states). An episode that did not finish (driver
gone, rewards missing) is run again on the same seed. Records go to ``DIR/metrics.jsonl`` in the one-process loop's
``eval`` row (train/metrics.py: ``kind``, ``env_steps``, ``updates``, ``wall_s`` + ``policy_version``,
``success_rate``, ``return_mean``, ``max_stage_mean``, ``stage_reached_<k>``, ...), so ``plot_curve`` draws it and
``robohorizon train`` prints it (graph/progress.py). ``env_steps`` / ``updates`` are the learner's at the publish,
read from its version log, so the eval pair runs where it can read the learner's run directory (graph_spec puts
it next to the learner); a version with no line there is never evaluated. A restart mid-round starts a new round;
the last record on disk says what was evaluated, so nothing is evaluated twice.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

from robohorizon_nodes.graph.policy_versions import PolicyVersionLog
from robohorizon_nodes.train.evaluate import eval_seeds, summarize
from robohorizon_nodes.train.metrics import MetricsLog, read_metrics


class EvalRounds:
    def __init__(self, log_dir, versions: PolicyVersionLog, train_cfg, num_stages: int):
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        self.metrics = MetricsLog(log_dir, tensorboard=False)
        self.versions, self.num_stages = versions, int(num_stages)
        self.seeds = eval_seeds(train_cfg.eval_seed_base, train_cfg.eval_episodes)
        self.every = int(train_cfg.eval_every)
        done = [r for r in read_metrics(self.metrics.path) if r.get("kind") == "eval"]
        self.last_version = int(done[-1]["policy_version"]) if done else 0
        self.last_env_steps = int(done[-1]["env_steps"]) if done else 0
        self.records = len(done)
        self.round: dict | None = None      # {"learner": version-log line, "results": [...], "t0": monotonic}

    def due(self, newest_version: int) -> dict | None:
        """The version-log line of ``newest_version`` if a round on it is due now (module docstring), else None."""
        if newest_version <= self.last_version:
            return None
        learner = self.versions.lookup(newest_version)
        if learner is None or learner["env_steps"] - self.last_env_steps < self.every:
            return None
        return learner

    def next_seed(self, newest_version: int, swap: Callable[[], int]) -> int | None:
        """The seed of the next eval episode; starts a round (``swap()`` loads the newest weights and returns the
        version now running) when none is on and one is due; None when nothing is to be evaluated yet."""
        if self.round is None:
            learner = self.due(newest_version)
            if learner is None:
                return None
            running = swap()
            if running != learner["version"]:
                raise RuntimeError(f"eval: swapped in version {running}, expected {learner['version']}")
            self.round = {"learner": learner, "results": [], "t0": time.monotonic()}
        return self.seeds[len(self.round["results"])]

    def record(self, summary: dict) -> dict | None:
        """One finished eval episode (``data.episode.episode_summary``); the written row when the round is done."""
        if self.round is None:
            return None
        if summary["seed"] != self.seeds[len(self.round["results"])]:
            raise ValueError(f"eval: episode on seed {summary['seed']}, the round expected "
                             f"{self.seeds[len(self.round['results'])]}")
        self.round["results"].append(summary)
        if len(self.round["results"]) < len(self.seeds):
            return None
        learner, result = self.round["learner"], summarize(self.round["results"], self.seeds, self.num_stages)
        values = {k: v for k, v in result.items() if isinstance(v, (int, float))}
        values |= {f"stage_reached_{k + 1}": v for k, v in enumerate(result["stage_reached"])}
        values |= {"policy_version": learner["version"], "tag": "periodic", "seed_first": self.seeds[0],
                   "eval_s": round(time.monotonic() - self.round["t0"], 2), "time_unix": round(time.time(), 1)}
        row = self.metrics.write("eval", learner["env_steps"], learner["updates"], values)
        self.last_version, self.last_env_steps = learner["version"], learner["env_steps"]
        self.records += 1
        self.round = None
        return row
