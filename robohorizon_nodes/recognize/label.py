"""Rewards and stages for recorded episodes from a gated reward program (feeds the KMV-MAE reward head, §3.3).

    program = gated_offline_program("phone_on_base")          # plan compiler + gate on fresh expert demos
    rewards, stages = label_episode(episode, program)        # (T,) float32, (T,) int16

Labelling runs the program in the sandbox, all T steps in one child process.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from robohorizon_nodes.config import load_section, loaded_unless_given
from robohorizon_nodes.recognize.backends import offline_backend
from robohorizon_nodes.recognize.config import RecognizeConfig
from robohorizon_nodes.recognize.contract import RewardProgram
from robohorizon_nodes.recognize.sandbox import run_reward_program
from robohorizon_nodes.recognize.service import RewardGeneration, RewardService


class RewardProgramError(RuntimeError):
    """A program failed on an episode, or no program passed the gate."""


def _cfg(cfg: RecognizeConfig | None) -> RecognizeConfig:
    return loaded_unless_given("recognize", cfg)


def label_episodes(episodes: Sequence[Any], program: RewardProgram | str,
                   cfg: RecognizeConfig | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(rewards float32 (T,), stages int16 (T,))`` for each episode, all in one sandbox call."""
    cfg = _cfg(cfg)
    source = program.source if isinstance(program, RewardProgram) else program
    if not episodes:
        return []
    result = run_reward_program(source, [(ep.state_names, ep.state) for ep in episodes],
                                cpu_seconds=cfg.cpu_seconds, memory_mb=cfg.memory_mb, timeout_s=cfg.timeout_s)
    if not result.ok:
        raise RewardProgramError(f"reward program failed: {result.error}")
    return [(r.astype(np.float32), s.astype(np.int16)) for r, s in zip(result.rewards, result.stages)]


def label_episode(episode: Any, program: RewardProgram | str,
                  cfg: RecognizeConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-step reward (T,) float32 and completed stages (T,) int16 of ``episode`` under ``program``."""
    return label_episodes([episode], program, cfg)[0]


def record_gate_demos(task: str, count: int, resolution_px: int, seeds: Sequence[int] | None = None,
                      progress: bool = False) -> list:
    """Expert demos of ``task`` from the simulator (tiny images: the gate reads the task state only).

    With ``seeds`` given, exactly those; otherwise the first ``count`` *successful* demos from seed 0 on (a
    failed expert run says nothing about whether a reward program tracks the task's stages).
    """
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.scene import Scene

    scene = Scene(load_section("sim", preset="cpu", overrides={"resolution": resolution_px}))
    try:
        if seeds is not None:
            return [rollout_expert(scene, task, seed) for seed in seeds]
        from tqdm import tqdm

        demos = []
        with tqdm(total=count, desc=f"record {task} demos", unit="demo", disable=not progress) as bar:
            for seed in range(3 * count):
                episode = rollout_expert(scene, task, seed)
                if episode.succeeded:
                    demos.append(episode)
                    bar.update(1)
                if len(demos) == count:
                    return demos
        raise RewardProgramError(f"the expert for {task} succeeded on only {len(demos)} of {3 * count} seeds")
    finally:
        scene.close()


def generate_offline(task: str | Any, demos: Sequence[Any] | None = None,
                     cfg: RecognizeConfig | None = None) -> RewardGeneration:
    """Plan compiler (or, for ``reward_variant`` manual / sparse, the hand-written program) + gate for one task (a
    registered name or a TaskSpec); records demos if none are given."""
    cfg = _cfg(cfg)
    if isinstance(task, str):
        from robohorizon_nodes.sim.tasks import make_task

        spec = make_task(task).spec
    else:
        spec = task
    if demos is None:
        demos = record_gate_demos(spec.name, cfg.gate_demos, cfg.demo_resolution_px)
    return RewardService(cfg, offline_backend(cfg, spec)).generate(spec, demos)


def gated_offline_program(task: str | Any, demos: Sequence[Any] | None = None,
                          cfg: RecognizeConfig | None = None) -> RewardProgram:
    """The plan compiler's program for ``task`` after it passed the gate on expert demos."""
    result = generate_offline(task, demos, cfg)
    if not result.ok:
        last = result.report.attempts[-1] if result.report.attempts else None
        why = f"{last.check}: {last.reason}" if last else result.report.error
        source = "the plan compiler's" if result.report.backend == "offline" else f"the {result.report.backend}"
        raise RewardProgramError(f"{source} program for {result.task} did not pass the gate ({why})")
    return result.program
