"""Evaluate a trained run directory like the paper: success rate of the front-view policy on held-out seeds.

    result = evaluate_run("runs/pob/dreamer", episodes=50, seed_base=10_000)   # one run -> one JSON-ready dict
    rows = aggregate([result_a, result_b, result_c])    # per (task, agent): mean ± std over training seeds
    save_result(result, "benchmarks/results")           # the per-run JSON `robohorizon table` reads

Either kind of run (results/run_dirs.py): the policy is rebuilt from the learner checkpoint (``Learner.load`` /
``BCLearner.load`` -> ``export_policy`` -> ``Policy.load_weights``, the path weights take to the actors), the env
and the episode limit are the run's own, the returns come from the run's reward program, and the episodes are run by
the trainer's :class:`~robohorizon_nodes.train.collect.Collector` through :func:`~robohorizon_nodes.train.evaluate
.evaluate` (eval mode: no exploration; success = any step succeeds, MV-MWM). Before any episode runs, the seeds
``seed_base .. seed_base + episodes - 1`` are checked against every demo seed and every online training-episode seed
the run recorded (ValueError on overlap).
"""

from __future__ import annotations

import datetime
import hashlib
import json
import math
import time
from pathlib import Path
from typing import Callable

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.atomic import atomic_write_text
from robohorizon_nodes.data.episode import Episode
from robohorizon_nodes.graph.run_record import git_sha
from robohorizon_nodes.recognize.contract import RewardProgram
from robohorizon_nodes.results.recorded_paths import from_record, to_record
from robohorizon_nodes.results.results_table import mean_std, task_class
from robohorizon_nodes.results.rollout_video import write_rollout_video
from robohorizon_nodes.results.run_dirs import read_run
from robohorizon_nodes.sense.front_encoder import FrontEncoder
from robohorizon_nodes.train.agent_kinds import agent_kind
from robohorizon_nodes.train.evaluate import check_disjoint, eval_seeds, evaluate
from robohorizon_nodes.train.run_collector import open_collector

RESULT_FORMAT = "robohorizon-eval-run/1"
EVAL_SANDBOX_WALL_S = 300.0


def load_policy(checkpoint: Path, agent: str, feat_shape: tuple[int, int], max_delta_m: float):
    """The eval-mode policy of a learner checkpoint (``agent`` "dreamer" or "bc"); ValueError on a mismatch."""
    kind = agent_kind(agent)
    learner = kind.learner_class.load(checkpoint)
    if tuple(learner.feat_shape) != tuple(feat_shape):
        raise ValueError(f"{checkpoint}: trained on features {tuple(learner.feat_shape)}, the run's MAE gives "
                         f"{tuple(feat_shape)} (wrong --mae?)")
    return kind.policy_of(learner, max_delta_m), int(learner.updates) + int(getattr(learner, "skipped_updates", 0))


def evaluate_run(run_dir: str | Path, episodes: int = 50, seed_base: int = 10_000, video: int = 0,
                 video_dir: str | Path | None = None, agent: str | None = None,
                 printer: Callable[[str], None] | None = None,
                 on_episode: Callable[[int, Episode], None] | None = None) -> dict:
    """Evaluate one run directory; the JSON-ready result (see RESULT_FORMAT's fields in docs/train.md).

    ``agent``: the label the results table files this run under (default: the trainer's agent kind); ``video``:
    MP4s of the first ``video`` episodes into ``video_dir``; ``on_episode(i, episode)`` sees each finished Episode
    (benchmarks/failure_modes.py reads their task states). RunDirError / ValueError for a bad run or seeds."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    say = printer or (lambda line: None)
    info = read_run(run_dir)
    seeds = eval_seeds(seed_base, episodes)
    check_disjoint(seeds, info.demo_seeds, info.training_seeds)
    encoder = FrontEncoder.from_spec(info.mae, views=info.train_cfg.policy_views)
    policy, updates = load_policy(info.checkpoint, info.agent, encoder.feat_shape, info.sim_cfg.max_delta_m)
    program = RewardProgram(info.reward_program.read_text(), backend=info.reward_source["backend"])
    # The sandbox's 20 s wall-clock cap timed out labelling one episode at load average 25 (measured); the program
    # is already gated and its CPU cap stays, so only the wall clock is relaxed here.
    recognize_cfg = load_section("recognize", overrides={"timeout_s": EVAL_SANDBOX_WALL_S})
    collector = open_collector(info.task, info.sim_cfg, encoder, policy, program, recognize_cfg,
                               info.train_cfg.max_episode_steps)
    env = collector.env
    videos: list[str] = []

    def episode_done(i, episode):
        if on_episode is not None:
            on_episode(i, episode)
        if i < video:
            out_dir = Path(video_dir or ".")
            path = out_dir / f"{Path(info.run_dir).name}_{run_tag(info.run_dir)}_seed{episode.seed}.mp4"
            write_rollout_video(episode, path, num_stages=env.task.spec.horizon)
            videos.append(str(path))
        say(f"  episode {i + 1}/{episodes} seed {episode.seed}: {'success' if episode.success.any() else 'failure'},"
            f" furthest stage {int(episode.stage.max())}, {len(episode) - 1} steps")

    say(f"[eval] {info.run_dir} ({info.kind}, {info.task}, {info.agent}, {updates} updates): {episodes} episodes, "
        f"seeds {seeds[0]}..{seeds[-1]} (disjoint from {len(info.demo_seeds)} demo and {len(info.training_seeds)} "
        f"training-episode seeds)")
    t0 = time.monotonic()
    try:
        result = evaluate(collector, seeds, on_episode=episode_done)
    finally:
        env.close()
    result |= {"seed_base": int(seed_base), "eval_s": round(time.monotonic() - t0, 1),
               "max_episode_steps": int(collector.step_limit)}
    spec = env.task.spec
    return {
        "format": RESULT_FORMAT, "run_dir": to_record(info.run_dir), "run_name": Path(info.run_dir).name,
        "kind": info.kind,
        "task": info.task, "horizon": int(spec.horizon), "task_class": task_class(info.task),
        "agent": agent or info.agent, "trainer_agent": info.agent, "preset": info.preset,
        "training_seed": info.training_seed, "mae": _recorded_spec(info.mae),
        "demos": to_record(info.demos),
        "checkpoint": {"path": to_record(info.checkpoint), "updates": updates},
        "reward_source": _recorded_reward_source(info.reward_source), "budget": info.budget,
        "seeds_checked": {"demo": len(info.demo_seeds), "training_episodes": len(info.training_seeds)},
        "inputs": {"demos": len(info.demo_seeds), "mae_steps": mae_steps(info)},
        "eval": result, "videos": [to_record(v) for v in videos], "notes": info.notes,
        "evaluated_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "git_sha": git_sha(Path(__file__).resolve().parents[2]),
        "success_rate": result["success_rate"], "success_ci95": wilson_interval(
            int(round(result["success_rate"] * result["episodes"])), result["episodes"]),
        "first_stage_rate": result["stage_reached"][0] if result["stage_reached"] else None,
    }


def mae_steps(info) -> int | None:
    """The pretraining steps of a run's frozen encoder: the run's own ``mae_steps`` when it pretrained the encoder
    into its directory, else the encoder's eval.json (written when `robohorizon pretrain` ends); None when neither
    says (a random or pre-trained encoder, or a checkpoint from before eval.json)."""
    mae = Path(str(info.mae))
    try:
        if mae.resolve().is_relative_to(Path(info.run_dir).resolve()):
            return int(info.train_cfg.mae_steps)
        return int(json.loads((mae / "eval.json").read_text())["step"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def _recorded_spec(mae: str | None) -> str | None:
    """The encoder spec as a result records it: a directory in the repository relative to it; a spec that names
    no existing path (``random``, a pre-trained model's name) as it is."""
    if mae is None or not Path(str(mae)).exists():
        return mae
    return to_record(mae)


def _recorded_reward_source(source: dict) -> dict:
    return dict(source, program=to_record(source["program"])) if source.get("program") else source


def run_tag(run_dir: str | Path) -> str:
    """6 hex digits of the run directory's absolute path: file names of two runs both called "seed0" differ."""
    return hashlib.sha256(str(Path(run_dir).absolute()).encode()).hexdigest()[:6]


def save_result(record: dict, folder: str | Path) -> Path:
    """``record`` (one evaluate_run result) as FOLDER/<task>__<agent>__<run>_<hash of run_dir>.json, atomically;
    the file `robohorizon table` reads."""
    tag = run_tag(from_record(record["run_dir"]))
    path = Path(folder) / f"{record['task']}__{record['agent']}__{record['run_name']}_{tag}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(record, indent=1))
    return path


def wilson_interval(successes: int, n: int, z: float = 1.96) -> list[float]:
    """95% Wilson score interval of a success rate (how far ``n`` episodes pin it down)."""
    if n <= 0:
        return [0.0, 1.0]
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [round(max(0.0, centre - half), 4), round(min(1.0, centre + half), 4)]


def aggregate(results: list[dict]) -> list[dict]:
    """One row per (task, agent): success mean ± std over the runs (training seeds), n, and each run's rate."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in results:
        groups.setdefault((r["task"], r["agent"]), []).append(r)
    rows = []
    for (task, agent), runs in groups.items():
        mean, std = mean_std([r["eval"]["success_rate"] for r in runs])
        seeds = [r["training_seed"] for r in runs]
        rows.append({"task": task, "agent": agent, "n": len(runs), "success_mean": mean, "success_std": std,
                     "episodes_per_run": sorted({r["eval"]["episodes"] for r in runs}),
                     "runs": [{"run_dir": r["run_dir"], "training_seed": r["training_seed"],
                               "success_rate": r["eval"]["success_rate"]} for r in runs],
                     "duplicate_training_seeds": sorted({s for s in seeds if seeds.count(s) > 1})})
    return rows
